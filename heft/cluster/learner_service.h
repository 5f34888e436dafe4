// The central learner of the distributed mode (services/learner): consumes
// TrajectoryChunks from any number of rollout workers, runs the same PPO /
// RMA phase as `heft train` (RmaLearner, unchanged), publishes parameters to
// the param_server after each update, and writes the same TensorBoard logs.
//
// Policy lag: a chunk acted with version v arriving at learner version V has
// lag V - v. Chunks with lag > max_policy_lag are dropped (and counted);
// the others are corrected: their values are recomputed with the current
// critic, and PPO's clipped ratio uses the behaviour log-probabilities they
// carry. Bad chunks (unparseable, truncated, another robot config or
// layout, from the future) are rejected, logged and counted; the learner
// keeps running.
//
// On start it waits for the param_server and resumes from its latest
// version (never publishing a lower one); with none stored it starts fresh.
#pragma once

#include <atomic>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "heft/cluster/cluster_config.h"
#include "heft/cluster/service_identity.h"
#include "heft/transport/bus.h"

namespace heft::cluster {

struct LearnerCounters {
  int64_t chunks_received = 0;
  int64_t chunks_accepted = 0;
  int64_t chunks_dropped_lag = 0;  // too old: lag > max_policy_lag, or acted in the previous phase
  int64_t chunks_rejected = 0;
  std::map<std::string, int64_t> rejected_by_reason;  // first words of the reason
  int64_t frames_received = 0;  // in received chunks that parsed
  int64_t frames_trained = 0;   // in accepted chunks used by updates (this run)
  int64_t iterations = 0;       // updates this run
  std::vector<int64_t> lag_histogram;
  // Per worker incarnation ("id/incarnation"), the 64 most recently heard.
  struct PerWorker {
    int64_t chunks = 0, frames = 0, accepted = 0;
    int64_t max_sequence = -1;  // sequences start at 0 per incarnation
    int64_t last_seen = 0;      // chunks_received when last heard
    // Chunks the worker numbered but that never arrived (lost in flight,
    // e.g. when a learner died with them queued).
    int64_t missing() const { return max_sequence + 1 - chunks; }
  };
  std::map<std::string, PerWorker> per_worker;
};

struct LearnerResult {
  int64_t iterations = 0;  // total, including resumed ones
  int64_t frames = 0;      // total trained frames, including resumed ones
  int64_t version = 0;     // last version published
  double frames_per_second = 0;
  // Steady state: frames trained after the first update of this run over
  // the time since it (no start-up, no worker warm-up).
  double steady_frames_per_second = 0;
  std::string checkpoint;  // the local checkpoint written at the end
};

class LearnerService {
 public:
  // `bus` carries parameters and heartbeats, `data_bus` the trajectory
  // chunks (its own DDS domain; the same Bus is fine in memory).
  LearnerService(transport::Bus& bus, transport::Bus& data_bus, const LoadedClusterConfig& config, std::string id);
  ~LearnerService();

  // Waits for the param_server (heartbeat or announcement), resumes from its
  // latest version or starts fresh, and publishes the first version.
  // Returns false if `stop` was raised first.
  bool Start(const std::atomic<bool>& stop);
  // Trains until the train config's budget is spent or `stop`; writes the
  // result as key=value lines to <run_dir>/learner_result.txt.
  LearnerResult Run(const std::atomic<bool>& stop);
  // One step (tests): handles at most one chunk, waiting up to timeout_s,
  // and updates when a batch is full. True if a chunk was handled.
  bool Poll(double timeout_s);
  bool BudgetDone() const;

  int64_t version() const;
  const LearnerCounters& counters() const;
  const ServiceIdentity& identity() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace heft::cluster
