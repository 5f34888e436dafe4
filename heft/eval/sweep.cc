#include "heft/eval/sweep.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/motion/motion_library.h"

namespace heft {
namespace {

namespace fs = std::filesystem;

double ParseKg(const std::string& part, const std::string& text) {
  char* end = nullptr;
  const double v = std::strtod(part.c_str(), &end);
  if (part.empty() || end != part.c_str() + part.size() || !std::isfinite(v)) {
    ThrowError("--payload '{}': '{}' is not a number; expected low:high:step in kg, e.g. 0:30:5", text, part);
  }
  return v;
}

}  // namespace

std::vector<double> ParsePayloadGrid(const std::string& text) {
  std::vector<std::string> parts;
  size_t begin = 0;
  while (true) {
    const size_t colon = text.find(':', begin);
    parts.push_back(text.substr(begin, colon == std::string::npos ? std::string::npos : colon - begin));
    if (colon == std::string::npos) break;
    begin = colon + 1;
  }
  if (parts.size() != 1 && parts.size() != 3) {
    ThrowError("--payload '{}': expected low:high:step in kg (e.g. 0:30:5) or one load", text);
  }
  const double low = ParseKg(parts[0], text);
  const double high = parts.size() == 3 ? ParseKg(parts[1], text) : low;
  const double step = parts.size() == 3 ? ParseKg(parts[2], text) : 0.0;
  if (low < 0 || high > kMaxEvalLoadKg || low > high) {
    ThrowError("--payload '{}': loads {}..{} kg: expected 0 <= low <= high <= {} kg (total two-hand load)", text, low,
               high, kMaxEvalLoadKg);
  }
  if (low == high) return {low};
  if (!(step > 0)) ThrowError("--payload '{}': step {} kg: expected > 0", text, step);
  const double n = (high - low) / step;
  if (std::abs(n - std::round(n)) > 1e-6) {
    ThrowError("--payload '{}': (high - low) / step = {}: expected a whole number, so the grid ends on {} kg", text,
               n, high);
  }
  std::vector<double> loads;
  for (int k = 0; k <= static_cast<int>(std::round(n)); ++k) loads.push_back(low + k * step);
  loads.back() = high;
  return loads;
}

const std::vector<std::string>& EvalSplitNames() {
  static const std::vector<std::string> names = {"d_vr", "d_random", "d_dynamic"};
  return names;
}

EvalSplit ResolveEvalSplit(const std::string& spec, const std::string& splits_dir) {
  const auto& names = EvalSplitNames();
  const bool named = std::find(names.begin(), names.end(), spec) != names.end();
  const fs::path dir = named ? fs::path(splits_dir) / spec : fs::path(spec);
  if (!fs::is_directory(dir) || !fs::exists(dir / "index.pb")) {
    if (named) {
      ThrowError("--motions '{}': split '{}' does not exist: no motion library at {} (make it with `heft motion "
                 "split` (d_random, d_dynamic) or `heft motion pair` (d_vr), or pass --splits DIR)",
                 spec, spec, dir.string());
    }
    ThrowError("--motions '{}': split '{}' does not exist: expected d_vr, d_random or d_dynamic (under --splits "
               "{}) or a motion library directory",
               spec, spec, splits_dir);
  }
  return {named ? spec : dir.filename().string(), dir.string()};
}

std::shared_ptr<const MotionSet> LoadEvalSplit(const EvalSplit& split, const RobotModel& robot) {
  auto lib = MotionLibrary::Open(split.dir);
  if (lib->robot() != robot.name()) {
    ThrowError("{}: field robot: split '{}' holds '{}' motions, but --robot is '{}'", split.dir, split.name,
               lib->robot(), robot.name());
  }
  if (lib->size() == 0) ThrowError("{}: split '{}' has no clips", split.dir, split.name);
  for (size_t i = 0; i < lib->size(); ++i) {
    const LibraryEntry& e = lib->entry(i);
    if (split.name == "d_vr" && !e.has_raw) {
      ThrowError("{}: clip '{}' has no raw stream: D_VR evaluates raw VR-like streams against their clean pairs "
                 "(make it with `heft motion pair`)", split.dir, e.name);
    }
    if ((split.name == "d_random" || split.name == "d_dynamic") && e.split != split.name) {
      ThrowError("{}: clip '{}' is labeled split '{}', not '{}': held-out splits come from `heft motion split`",
                 split.dir, e.name, e.split, split.name);
    }
  }
  return lib->LoadSet();
}

SweepResult RunPayloadSweep(const config::EnvConfig& training, std::shared_ptr<const RobotModel> robot,
                            std::shared_ptr<const MotionSet> motions, const BatchPolicy& policy,
                            const std::vector<double>& loads_kg, const RolloutOptions& options,
                            const std::string& policy_label, const std::string& split_name, bool keep_rollouts) {
  auto log = GetLogger("eval");
  SweepResult out;
  for (double load : loads_kg) {
    RolloutOptions o = options;
    o.payload_kg = load;
    std::vector<RolloutTrace> rollouts = RunRollouts(training, robot, motions, policy, o);
    SweepRow row{policy_label, robot->name(), split_name, load, ComputeMetrics(rollouts)};
    log->info("{} on {} at {} kg: success {:.3f} ({}/{}), e_xy {:.3f} m, MPJPE {:.4f} m (root-relative {:.4f} m), "
              "e_v {:.3f} m/s, e_w {:.3f} rad/s, joint acc {:.1f} rad/s^2 (reference {:.1f}) over {} frames",
              policy_label, split_name, load, row.metrics.success, row.metrics.successes, row.metrics.rollouts,
              row.metrics.final_xy_error_m, row.metrics.mpjpe_m, row.metrics.mpjpe_local_m,
              row.metrics.root_lin_vel_error_mps, row.metrics.root_ang_vel_error_radps, row.metrics.joint_acc_radps2,
              row.metrics.ref_joint_acc_radps2, row.metrics.frames);
    out.rows.push_back(row);
    if (keep_rollouts) {
      out.rollouts.insert(out.rollouts.end(), std::make_move_iterator(rollouts.begin()),
                          std::make_move_iterator(rollouts.end()));
    }
  }
  return out;
}

}  // namespace heft
