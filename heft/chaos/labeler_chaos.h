// `heft chaos labeler`: the labeler farm (a coordinator and workers, the
// real service binaries over Cyclone DDS on loopback, its SQLite store)
// soaked under a seeded fault schedule (fault_schedule.h: kills, pauses,
// resent submits, an intruder, and coordinator kills that leave a torn
// write-ahead log) while jobs keep arriving, with the farm's invariants
// checked throughout:
// - the store passes SQLite's integrity check after every coordinator kill
//   (on a copy of the files the kill left) and once the restarted
//   coordinator has opened it;
// - every submit key makes one job, whatever is retried (no job lost or
//   duplicated);
// - every job finishes, each window's label stored once (the store's key
//   allows no second) and equal to the in-process Algorithm 1's
//   (LabelAllInProcess) on the same library, expert and grid, and nothing
//   an intruder said is stored;
// - no service exits on its own.
// Each broken invariant names the fault that preceded it.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

#include "heft/chaos/fault_schedule.h"
#include "heft/labeler/job_store.h"
#include "heft/env.pb.h"

namespace heft::chaos {

struct LabelerChaosOptions {
  double minutes = 2;  // faults are injected for this long; then the farm settles
  uint64_t seed = 1;
  std::string dir;  // run folder: logs/, jobs.db, the jobs' motion library (created)
  int workers = 2;
  int domain = 90;             // the farm's DDS domain (loopback)
  int clips = 4;               // procedural G1 clips in the jobs' library (about 2 windows each)
  double lease_s = 2;          // the coordinator's lease time-out
  double mean_fault_interval_s = 6;
  double settle_timeout_s = 600;  // after the faults, for every job to finish
  // "NAME=VALUE" environment entries for the workers (fault injection in
  // the soak's own test: HEFT_FAULT_WRONG_LABELS=1 makes their labels wrong).
  std::vector<std::string> worker_env;
  // Polled each pass: set, the soak stops (reported as broken) and stops
  // the farm (a Ctrl-C of `heft chaos`). May be null.
  const std::atomic<bool>* stop = nullptr;
};

// The labeler soak's fault kinds. Its corrupt restart kills the
// coordinator and appends a torn frame to the store's write-ahead log.
std::vector<FaultKind> LabelerFaultKinds();

struct LabelerChaosReport {
  // Recovered: a window was stored after the fault ended, by the worker
  // the fault hit (a coordinator fault or an intruder: by any worker); for
  // a resent submit, the retry got its job back. Overtaken: the soak ended
  // (or a kill came) first.
  FaultTally faults[kNumFaultKinds] = {};
  int jobs = 0;
  int windows = 0;             // labeled, over all jobs
  int integrity_checks = 0;    // of the store, after coordinator kills and at the end
  int64_t duplicates = 0;      // results the store counted twice (raced leases), kept once
  std::vector<std::string> broken;  // one line per broken invariant
  bool ok() const { return broken.empty(); }
};

// Runs the soak. Throws heft::Error if the farm cannot be set up (the
// labeler binary, the run folder, the library); a broken invariant is a
// line of the report, not an exception.
LabelerChaosReport RunLabelerChaos(const LabelerChaosOptions& options);

// The summary table: faults injected and recovered per kind, the worst
// recovery, the jobs and windows, then each broken invariant.
std::string FormatLabelerChaosReport(const LabelerChaosReport& report);

// One finished job's stored results against the in-process labels of its
// library and grid (`reference`): the job is done, has a result for each
// of its `info.total` tasks once (task indices 0..total-1), each
// cap equal to the reference's for its (motion, window), and none from
// `intruder`. Returns one line per problem, prefixed with the job id.
std::vector<std::string> CheckJobResults(const labeler::JobInfo& info,
                                         const std::vector<labeler::TaskResultRow>& rows,
                                         const config::PayloadCapsFile& reference, const std::string& intruder);

}  // namespace heft::chaos
