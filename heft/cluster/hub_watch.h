// A service that exits once a hub it needs stays unmatched, so that a
// restart resolves the hubs' names again. Cyclone DDS resolves the peer
// names of its config once, when the participant starts: a hub (the
// learner, the param_server, the labeler coordinator) that comes back at
// another address, as a recreated container does, is never found again by
// a process that is already running. Rollout and labeler workers are
// stateless, so their restart (compose's restart policy) costs nothing.
#pragma once

#include <chrono>
#include <map>
#include <string>

#include <fmt/format.h>

#include "heft/common/error.h"

namespace heft::cluster {

// Thrown by HubWatch::Check; a service's main exits kHubLostExitCode on it.
class HubLost : public Error {
 public:
  using Error::Error;
};

// EX_TEMPFAIL: try again (a restart).
constexpr int kHubLostExitCode = 75;

class HubWatch {
 public:
  using Clock = std::chrono::steady_clock;

  // limit_s <= 0: Check never throws. `option` names the setting in the
  // message ("worker.hub_lost_exit_s").
  HubWatch(std::string who, double limit_s, std::string option)
      : who_(std::move(who)), limit_s_(limit_s), option_(std::move(option)) {}

  // Throws HubLost once every Check of `hub` for limit_s has seen it
  // unmatched (`matched` 0): the time counts from the first such Check
  // after a match (or of all, for a hub never matched: a name that did not
  // resolve at start is never found either) and restarts at a match.
  void Check(const std::string& hub, int matched, Clock::time_point now = Clock::now()) {
    if (limit_s_ <= 0) return;
    if (matched > 0) {
      unmatched_since_.erase(hub);
      return;
    }
    const Clock::time_point since = unmatched_since_.try_emplace(hub, now).first->second;
    if (std::chrono::duration<double>(now - since).count() >= limit_s_) {
      throw HubLost(fmt::format("{}: no {} matched for {:g} s ({}): exiting, so that a restart resolves the hubs' "
                                "names again (a hub may have come back at another address)",
                                who_, hub, limit_s_, option_));
    }
  }

 private:
  std::string who_;
  double limit_s_;
  std::string option_;
  std::map<std::string, Clock::time_point> unmatched_since_;
};

}  // namespace heft::cluster
