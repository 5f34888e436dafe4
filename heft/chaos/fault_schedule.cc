#include "heft/chaos/fault_schedule.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/rng.h"

namespace heft::chaos {

static_assert(static_cast<int>(FaultKind::kDiskFull) + 1 == kNumFaultKinds, "kNumFaultKinds: the enum's size");

bool FaultHasTarget(FaultKind kind) {
  return kind == FaultKind::kKill || kind == FaultKind::kPause;
}

const char* FaultKindName(FaultKind kind) {
  switch (kind) {
    case FaultKind::kKill:
      return "kill";
    case FaultKind::kPause:
      return "pause";
    case FaultKind::kDuplicateRequest:
      return "duplicate_request";
    case FaultKind::kIntruder:
      return "intruder";
    case FaultKind::kCorruptRestart:
      return "corrupt_restart";
    case FaultKind::kDiskFull:
      return "disk_full";
  }
  return "?";
}

std::vector<ScheduledFault> DrawFaultSchedule(uint64_t seed, const FaultScheduleOptions& o) {
  if (!(o.duration_s > 0)) ThrowError("fault schedule: duration_s {}: expected > 0", o.duration_s);
  if (!(o.first_s >= 0)) ThrowError("fault schedule: first_s {}: expected >= 0", o.first_s);
  if (!(o.mean_interval_s > 0)) ThrowError("fault schedule: mean_interval_s {}: expected > 0", o.mean_interval_s);
  if (o.num_targets < 1) ThrowError("fault schedule: num_targets {}: expected >= 1", o.num_targets);
  if (!(o.min_hold_s >= 0 && o.max_hold_s >= o.min_hold_s)) {
    ThrowError("fault schedule: hold times [{}, {}] s: expected 0 <= min <= max", o.min_hold_s, o.max_hold_s);
  }
  if (o.kinds.empty()) ThrowError("fault schedule: no fault kinds");
  Rng rng(seed, /*stream=*/0xC4A05);
  std::vector<FaultKind> first = o.kinds;
  for (size_t i = first.size(); i > 1; --i) std::swap(first[i - 1], first[rng.UniformInt(i)]);
  // Kills and pauses go first to the services they have not hit yet.
  std::vector<std::vector<int>> unhit(kNumFaultKinds);
  for (auto& targets : unhit) {
    for (int k = 0; k < o.num_targets; ++k) targets.push_back(k);
  }
  std::vector<ScheduledFault> out;
  double t = o.first_s;
  while (true) {
    t += -o.mean_interval_s * std::log(1.0 - rng.Uniform());
    if (t >= o.duration_s) break;
    ScheduledFault f;
    f.at_s = t;
    f.kind = out.size() < first.size() ? first[out.size()] : o.kinds[rng.UniformInt(o.kinds.size())];
    std::vector<int>& fresh = unhit[static_cast<int>(f.kind)];
    if (!FaultHasTarget(f.kind)) {
      f.target = 0;
    } else if (!fresh.empty()) {
      const size_t pick = rng.UniformInt(fresh.size());
      f.target = fresh[pick];
      fresh.erase(fresh.begin() + static_cast<long>(pick));
    } else {
      f.target = static_cast<int>(rng.UniformInt(static_cast<uint64_t>(o.num_targets)));
    }
    f.hold_s = rng.Uniform(o.min_hold_s, o.max_hold_s);
    out.push_back(f);
  }
  return out;
}

std::string DescribeFault(const ScheduledFault& f, const std::vector<std::string>& targets) {
  const std::string target =
      f.target >= 0 && f.target < static_cast<int>(targets.size()) ? targets[f.target] : fmt::format("#{}", f.target);
  switch (f.kind) {
    case FaultKind::kKill:
      return fmt::format("kill -9 of {} (down {:.1f} s) at {:.1f} s", target, f.hold_s, f.at_s);
    case FaultKind::kPause:
      return fmt::format("SIGSTOP of {} for {:.1f} s at {:.1f} s", target, f.hold_s, f.at_s);
    case FaultKind::kDuplicateRequest:
      return fmt::format("a duplicated request at {:.1f} s", f.at_s);
    case FaultKind::kIntruder:
      return fmt::format("an intruder's malformed messages at {:.1f} s", f.at_s);
    case FaultKind::kCorruptRestart:
      return fmt::format("a kill in the middle of a write, a half-written file left, a restart at {:.1f} s", f.at_s);
    case FaultKind::kDiskFull:
      return fmt::format("a full disk under the store (at least {:.1f} s) at {:.1f} s", f.hold_s, f.at_s);
  }
  return "?";
}

std::string FormatBrokenInvariants(const std::vector<std::string>& broken) {
  if (broken.empty()) return "invariants: all held\n";
  std::string out = fmt::format("invariants: {} broken\n", broken.size());
  constexpr size_t kShown = 20;
  for (size_t i = 0; i < std::min(kShown, broken.size()); ++i) out += "  BROKEN: " + broken[i] + "\n";
  if (broken.size() > kShown) out += fmt::format("  ... and {} more\n", broken.size() - kShown);
  return out;
}

std::string FormatFaultTable(const std::vector<FaultKind>& kinds, const FaultTally (&tallies)[kNumFaultKinds]) {
  std::string out = fmt::format("{:<18} {:>9} {:>10} {:>10} {:>8} {:>16}\n", "fault", "injected", "recovered",
                                "overtaken", "skipped", "worst recovery");
  for (const FaultKind kind : kinds) {
    const FaultTally& t = tallies[static_cast<int>(kind)];
    out += fmt::format("{:<18} {:>9} {:>10} {:>10} {:>8} {:>14.1f} s\n", FaultKindName(kind), t.injected,
                       t.recovered, t.overtaken, t.skipped, t.worst_recovery_s);
  }
  return out;
}

}  // namespace heft::chaos
