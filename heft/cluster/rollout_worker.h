// A stateless rollout worker (services/rollout_worker): its only state is
// its config (robot, motions, env count, seed). It fetches the latest
// parameters from the param_server, steps a batched environment with them,
// and streams TrajectoryChunks to the learner; it swaps in new parameters
// between chunks and heartbeats. It outlives the learner and the
// param_server: without a learner it holds its chunk (no silent loss) and
// waits; without a param_server it keeps the parameters it has. With
// worker.hub_lost_exit_s, a hub unmatched that long ends Run with HubLost
// (hub_watch.h: its service exits for a restart that resolves the hubs'
// names anew).
#pragma once

#include <atomic>
#include <memory>
#include <string>

#include "heft/cluster/cluster_config.h"
#include "heft/cluster/hub_watch.h"
#include "heft/cluster/service_identity.h"
#include "heft/motion/motion_set.h"
#include "heft/transport/bus.h"

namespace heft::cluster {

struct RolloutWorkerCounters {
  int64_t chunks_sent = 0;
  int64_t frames_sent = 0;
  int64_t send_retries = 0;  // writes that back-pressure timed out (then retried)
  int64_t parameter_swaps = 0;
  int64_t version = 0;  // parameters in use (0: none yet)
};

class RolloutWorker {
 public:
  // `motions` null: the train config's library or the built-in clips.
  // `bus` carries parameters and heartbeats, `data_bus` the chunks.
  RolloutWorker(transport::Bus& bus, transport::Bus& data_bus, const LoadedClusterConfig& config, std::string id,
                int worker_index, std::shared_ptr<const MotionSet> motions = nullptr);
  ~RolloutWorker();

  // Until `stop`: parameters, chunk, send, heartbeat.
  void Run(const std::atomic<bool>& stop);

  // One cycle (tests): takes newer parameters if announced, then rolls out
  // and sends one chunk. Returns false if there are no parameters yet or
  // the chunk could not be sent within `send_timeout_s`.
  bool Cycle(double send_timeout_s);

  const RolloutWorkerCounters& counters() const;
  const ServiceIdentity& identity() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace heft::cluster
