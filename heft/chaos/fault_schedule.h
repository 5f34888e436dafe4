// A seeded schedule of faults for a chaos soak (`heft chaos`): when each
// fault comes, what it is, which service it hits and how long it holds.
// Pure: no processes, no clock; the soak (labeler_chaos.h) carries it out.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace heft::chaos {

enum class FaultKind {
  kKill,              // kill -9, restarted after hold_s
  kPause,             // SIGSTOP for hold_s, then SIGCONT
  kDuplicateRequest,  // a request sent again with the key of an earlier one
  kIntruder,          // malformed and lying messages from a process of no role
  kCorruptRestart,    // a kill in the middle of a file write, a half-written file left, a restart
  kDiskFull,          // the service's store on a full disk (a small tmpfs filled) for at least hold_s
};
constexpr int kNumFaultKinds = 6;
const char* FaultKindName(FaultKind kind);

struct ScheduledFault {
  double at_s = 0;  // since the soak started
  FaultKind kind = FaultKind::kKill;
  int target = 0;      // index into the soak's services (kKill, kPause)
  double hold_s = 0;   // down time (kKill), pause (kPause) or least time full (kDiskFull)
};

struct FaultScheduleOptions {
  double duration_s = 120;      // faults are drawn in [first_s, duration_s)
  double first_s = 5;           // no fault before this
  double mean_interval_s = 6;   // exponential gaps between faults
  int num_targets = 1;          // services the kills and pauses pick from
  double min_hold_s = 0.5, max_hold_s = 4;  // uniform hold times
  std::vector<FaultKind> kinds = {FaultKind::kKill, FaultKind::kPause, FaultKind::kDuplicateRequest,
                                  FaultKind::kIntruder};
};

// The faults of one soak, in time order, a function of (seed, options)
// alone. Kinds are drawn uniformly from options.kinds, except that every
// kind comes at least once when the schedule has room (the first
// |kinds| faults are a seeded permutation of them), and each kind hits
// every target once before it hits any twice (then targets are uniform
// over [0, num_targets)). Throws heft::Error naming the option on a
// negative or empty setting.
std::vector<ScheduledFault> DrawFaultSchedule(uint64_t seed, const FaultScheduleOptions& options);

// Whether a kind hits a service drawn from the targets (kills, pauses; a
// corrupt restart always hits the service that writes the files).
bool FaultHasTarget(FaultKind kind);

// "kill -9 of worker-1 for 1.3 s at 12.4 s" (target names from `targets`;
// a corrupt restart names no target: the soak picks the service that
// writes files).
std::string DescribeFault(const ScheduledFault& fault, const std::vector<std::string>& targets);

// What a soak did about each kind of fault.
struct FaultTally {
  int injected = 0;
  int recovered = 0;            // the service recovered after it (what that means is the soak's)
  int overtaken = 0;            // the soak ended (or a kill came) before a recovery could show
  int skipped = 0;              // not injected: its target was already down or paused
  double worst_recovery_s = 0;  // from the fault's end to the recovery
};

// The table "fault injected recovered overtaken skipped worst recovery",
// one row per kind of `kinds` (the soak's).
std::string FormatFaultTable(const std::vector<FaultKind>& kinds, const FaultTally (&tallies)[kNumFaultKinds]);

// "invariants: all held", or the count and the first 20 lines.
std::string FormatBrokenInvariants(const std::vector<std::string>& broken);

}  // namespace heft::chaos
