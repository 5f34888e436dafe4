// A labeler farm worker: leases one task (a motion window) at a time from
// the coordinator, labels it with Algorithm 1 (heft/wpc WindowLabeler, the
// same code as the in-process reference), renews its lease while it works,
// and reports the cap. A lease the coordinator revokes (cancelled job, or
// expired and taken over) is dropped within a fraction of a second, mid-
// rollout if need be. Stateless apart from a cache of the current job's
// labeler (library, expert, rollout env), keyed by job id and spec (a
// coordinator on a fresh store reuses job ids). Survives the coordinator going
// away: it keeps asking.
#pragma once

#include <atomic>
#include <memory>
#include <string>

#include "heft/cluster/hub_watch.h"
#include "heft/cluster/service_identity.h"
#include "heft/env.pb.h"
#include "heft/labeler.pb.h"
#include "heft/transport/bus.h"
#include "heft/wpc/window_search.h"

namespace heft {
class ExpertPolicy;
class RobotModel;
}

namespace heft::labeler {

struct FarmWorkerOptions {
  int num_threads = 1;             // env threads of the labeler (labels do not depend on it)
  double request_timeout_s = 1.0;  // how long to wait for a lease grant
  double heartbeat_period_s = 1.0;
  // Tasks per lease request: more amortizes the round trip and the store's
  // commits; each is renewed while the worker holds it.
  int tasks_per_lease = 2;
  // After n consecutive tasks that ended in errors, the worker waits
  // min(max_error_backoff_s, error_backoff_s x 2^(n-1)) before asking for
  // more (a local fault, a missing mount, must not fail task after task).
  double error_backoff_s = 1.0;
  double max_error_backoff_s = 30.0;
  // Run ends with cluster::HubLost once no coordinator has been matched for
  // this long (0: never), so that a restart resolves its name again
  // (heft/cluster/hub_watch.h).
  double hub_lost_exit_s = 0;
};

struct FarmWorkerCounters {
  int64_t windows = 0;   // results sent
  int64_t rollouts = 0;  // Algorithm 1's count, summed
  int64_t steps_simulated = 0;
  double label_seconds = 0;
  // Where a worker's time goes (wall seconds; heft bench labeler splits the
  // farm's CPU by cause with them): loading a job's robot, library, expert
  // and rollout env and each motion's clip (part of label_seconds); waiting
  // for the lease requests answered with work (a DDS round trip and the
  // coordinator's commit; idle polls are not counted); sending results.
  double load_seconds = 0;
  double lease_wait_seconds = 0;
  double send_seconds = 0;
  int64_t lease_requests = 0;  // answered with work
  int64_t errors = 0;
  int64_t revoked = 0;  // leases the coordinator revoked (cancelled job, taken over): stopped, no result sent
};

// "builtin:hold" (zero actions) and "builtin:reference" (PD to the clean
// reference): built-in deterministic experts for tests, smoke runs and
// benchmarks. nullptr for any other name (a checkpoint path).
std::shared_ptr<ExpertPolicy> BuiltinExpert(const std::string& name);
// Their env: configs/env/<robot>_tracking.textproto with the standby PD
// gains (policy gains cannot hold a robot up without a policy; see
// RobotSpec standby_kp_scale), so their caps depend on the load.
config::EnvConfig BuiltinExpertEnvConfig(const std::string& robot_name);

// The Algorithm 1 settings a job asks for. Throws heft::Error on a bad
// grid or method (the CLI and the coordinator check them at submit).
SearchSettings SearchSettingsOf(const LabelJobSpec& spec);

// A job's expert and the env its rollouts run in: a built-in expert on
// BuiltinExpertEnvConfig, or a checkpoint's teacher with the env it was
// trained in (LoadExpert). Throws heft::Error naming the checkpoint.
struct JobExpert {
  std::shared_ptr<ExpertPolicy> policy;
  config::EnvConfig env_config;
};
JobExpert LoadJobExpert(const std::string& expert, const RobotModel& robot);

// Throws heft::Error naming the file and both CRCs if the job's expert is a
// checkpoint whose CRC-64 now differs from the one recorded at submit
// (spec.expert_crc64; a job stored without it: expert_crc32): it changed
// since the job was submitted, and labels from it would not be the job's.
// Built-in experts pass.
void CheckJobExpertUnchanged(const LabelJobSpec& spec);

class FarmWorker {
 public:
  FarmWorker(transport::Bus& bus, const std::string& id, const FarmWorkerOptions& options = {});
  ~FarmWorker();

  // Leases, labels and reports the tasks of one grant. False if no task was
  // granted (or it is backing off after errors: it then waits at most 0.2 s).
  bool Step();
  // Steps until `stop`; then logs its counters as one "stats:" line of
  // key=value pairs, with the process's CPU seconds (cpu_s).
  void Run(const std::atomic<bool>& stop);
  const FarmWorkerCounters& counters() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace heft::labeler
