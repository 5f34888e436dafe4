// `heft chaos cluster`: the distributed trainer (param_server, learner and
// rollout workers, the real service binaries over Cyclone DDS on loopback,
// a small G1 teacher config) soaked under a seeded fault schedule
// (fault_schedule.h) until the learner finishes its budget, with its
// invariants checked throughout:
// - parameter versions never regress (the param_server's latest stored, the
//   learner's produced), across restarts too;
// - every version the param_server announces and serves verifies (CRC,
//   manifest version), also after it was killed in the middle of a write,
//   and the half-written files such a kill leaves are gone after its
//   restart;
// - with options.disk_full, the param_server's store is on a tmpfs that the
//   soak fills now and then: no version is stored while it is full, the
//   server keeps serving what it has, a write that met the full disk leaves
//   no temp file, and a newer version is stored once it empties;
// - every chunk the learner received is accounted for (received = accepted +
//   dropped for lag + rejected) in each of its heartbeats and in its result
//   (the learner's own bookkeeping), and the intruder's chunks are counted
//   as rejected;
// - the learner finishes its budget (exits 0 with frames >= the budget's:
//   frames, not iterations, carry over a learner restart);
// - no service exits by itself (but the learner at its budget).
// Each broken invariant names the fault that preceded it.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "heft/chaos/fault_schedule.h"

namespace heft::chaos {

struct ClusterChaosOptions {
  double minutes = 2;  // faults are injected for this long (or until the budget); then the run settles
  uint64_t seed = 1;
  std::string dir;  // run folder (created): cluster.textproto, run/ (params, logs, checkpoints)
  int workers = 2;
  int domain = 92;  // control domain; trajectories on domain + 1 (loopback)
  // The learner's budget in PPO updates of 64 frames (0: 300 per minute of faults; the
  // soak's tiny config makes about 6 updates a second on 2 idle cores, so
  // the budget outlasts the faults unless the machine is fast).
  int iterations = 0;
  double mean_fault_interval_s = 8;
  double settle_timeout_s = 900;  // after the faults, for the learner to finish its budget
  // kDiskFull faults: the param_server's store on a 64 MiB tmpfs of the
  // soak's own, filled to its last byte for a while. Needs a mount
  // namespace of this process's own (heft/common/mount_namespace.h: run
  // under `unshare -m --propagation private`, as root); Run throws without one.
  bool disk_full = false;
  // Polled each pass: set, the soak stops (reported as broken). May be null.
  const std::atomic<bool>* stop = nullptr;
};

// The cluster soak's fault kinds (with kDiskFull or without).
std::vector<FaultKind> ClusterFaultKinds(bool disk_full);

struct ClusterChaosReport {
  // Recovered, after the fault ended: a worker's fault, the learner took a
  // chunk of that worker; the learner's (or an intruder), it produced a
  // newer version; the param_server's, it stored a newer one. Overtaken:
  // the learner finished (or a kill came) first.
  FaultTally faults[kNumFaultKinds] = {};
  std::vector<FaultKind> kinds;   // the kinds the schedule drew from
  int budget = 0;                 // PPO iterations
  int64_t iterations = 0;         // the learner's result
  int64_t frames = 0;             // the learner's result; the budget is budget x 64 frames
  int64_t last_version = 0;       // the param_server's latest stored
  int64_t chunks_received = 0, chunks_accepted = 0, chunks_dropped_lag = 0, chunks_rejected = 0;
  int versions_verified = 0;      // fetched from the param_server and verified
  int intruder_messages = 0;      // malformed chunks and requests sent
  // Intrusions and replays whose chunks the learner that got them counted
  // as rejected (the chunk counts above are the last learner's only).
  int rejections_seen = 0;
  // Uploads the param_server refused for lack of space while the soak held
  // its disk full (its log's "No space left on device").
  int64_t disk_full_refusals = 0;
  std::vector<std::string> broken;  // one line per broken invariant
  bool ok() const { return broken.empty(); }
};

// Runs the soak. Throws heft::Error if the cluster cannot be set up (the
// service binaries, the run folder); a broken invariant is a line of the
// report, not an exception.
ClusterChaosReport RunClusterChaos(const ClusterChaosOptions& options);

std::string FormatClusterChaosReport(const ClusterChaosReport& report);

}  // namespace heft::chaos
