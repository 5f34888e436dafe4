#include "heft/eval/validation.h"

#include <filesystem>
#include <fstream>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/eval/csv.h"
#include "heft/eval/policy.h"
#include "heft/eval/rollout.h"
#include "heft/motion/motion_library.h"
#include "heft/rl/checkpoint.h"

namespace heft {
namespace {

namespace fs = std::filesystem;
using config::ValidationConfig;

constexpr const char* kCsvHeader = "phase,iteration,frames,clips,successes,exy_m,mpjpe_m,mpjpe_local_m,score,best";

}  // namespace

double ValidationScore(const EvalMetrics& m, ValidationConfig::Metric metric) {
  switch (metric) {
    case ValidationConfig::MPJPE: return m.mpjpe_m;
    case ValidationConfig::MPJPE_LOCAL: return m.mpjpe_local_m;
    case ValidationConfig::FINAL_XY_ERROR: break;
  }
  return m.final_xy_error_m;
}

bool RanksAbove(const ValidationRow& a, const ValidationRow& b) {
  if (a.metrics.successes != b.metrics.successes) return a.metrics.successes > b.metrics.successes;
  return a.score < b.score;
}

std::string CheckpointSelector::Describe(const ValidationRow& r) {
  return fmt::format("{}/{} clips, e_XY {:.3f} m, MPJPE {:.3f} m (local {:.4f} m)", r.metrics.successes,
                     r.metrics.rollouts, r.metrics.final_xy_error_m, r.metrics.mpjpe_m, r.metrics.mpjpe_local_m);
}

CheckpointSelector::CheckpointSelector(const config::TrainConfig& config) : config_(config) {
  HEFT_CHECK(config_.has_validation());
  robot_ = RobotModel::Load(config_.env_config().robot());
  const std::string& dir = config_.validation().motions();
  auto lib = MotionLibrary::Open(dir);
  if (lib->robot() != robot_->name()) {
    ThrowError("validation.motions {}: library is for robot '{}', the config trains '{}'", dir, lib->robot(),
               robot_->name());
  }
  if (lib->size() == 0) ThrowError("validation.motions {}: the library has no clips", dir);
  motions_ = lib->LoadSet();
  const std::string phase = PhaseName(config_.phase());
  csv_ = (fs::path(config_.run_dir()) / "validation" / (phase + ".csv")).string();
  best_path_ = BestCheckpointPath(config_.run_dir(), config_.phase());
  ReadCsv();
}

CheckpointSelector::~CheckpointSelector() = default;

void CheckpointSelector::ReadCsv() {
  std::ifstream in(csv_);
  if (!in) return;
  std::string line;
  int line_number = 0;
  std::optional<ValidationRow> last_best;
  const std::vector<std::string> header = eval_csv::SplitFields(kCsvHeader);
  while (std::getline(in, line)) {
    ++line_number;
    if (line_number == 1) {
      if (line != kCsvHeader) ThrowError("{}: line 1: expected the header '{}', got '{}'", csv_, kCsvHeader, line);
      continue;
    }
    if (line.empty()) continue;
    const auto f = eval_csv::SplitFields(line);
    if (f.size() != header.size()) {
      ThrowError("{}: line {}: expected {} fields, got {}", csv_, line_number, header.size(), f.size());
    }
    // Field i as a number, or an error naming the column.
    auto number = [&](int i) {
      try {
        return eval_csv::Number(f, i, csv_, line_number);
      } catch (const Error&) {
        ThrowError("{}: line {}: field {}: value '{}': expected a number", csv_, line_number, header[i], f[i]);
      }
    };
    ValidationRow r;
    r.phase = f[0];
    r.iteration = static_cast<int64_t>(number(1));
    r.frames = static_cast<int64_t>(number(2));
    r.metrics.rollouts = static_cast<int>(number(3));
    r.metrics.successes = static_cast<int>(number(4));
    r.metrics.success = r.metrics.rollouts > 0 ? double(r.metrics.successes) / r.metrics.rollouts : 0.0;
    r.metrics.final_xy_error_m = number(5);
    r.metrics.mpjpe_m = number(6);
    r.metrics.mpjpe_local_m = number(7);
    number(8);  // the score under the metric of its sitting
    r.score = ValidationScore(r.metrics, config_.validation().metric());
    const double best = number(9);
    if (best != 0 && best != 1) ThrowError("{}: line {}: field best: value '{}': expected 0 or 1", csv_, line_number, f[9]);
    r.best = best == 1;
    covered_.insert({r.phase, r.iteration});
    if (r.best) last_best = r;
  }
  if (last_best && !fs::exists(best_path_)) {
    GetLogger("validation")
        ->warn("{}: names a best checkpoint ({} iteration {}), but {} is missing: the next checkpoint validated "
               "becomes the best",
               csv_, last_best->phase, last_best->iteration, best_path_);
    last_best.reset();
  }
  best_ = last_best;
}

bool CheckpointSelector::Covers(const std::string& phase, int64_t iteration) const {
  return covered_.count({phase, iteration}) > 0;
}

ValidationRow CheckpointSelector::Validate(const std::string& checkpoint) {
  auto policy = LoadEvalPolicy(checkpoint, *robot_, config_.torch_threads());
  ValidationRow r;
  r.phase = PhaseName(policy->manifest().phase());
  r.iteration = policy->manifest().iteration();
  r.frames = policy->manifest().frames();
  RolloutOptions options;
  options.payload_kg = config_.validation().payload_kg();
  r.metrics = EvaluatePolicy(config_.env_config(), robot_, motions_,
                             [&](const VectorEnv& env, float* actions) { policy->Act(env, actions); }, options);
  r.score = ValidationScore(r.metrics, config_.validation().metric());
  r.best = !best_ || RanksAbove(r, *best_) || !fs::exists(best_path_);
  if (r.best) {
    fs::create_directories(fs::path(best_path_).parent_path());
    const std::string tmp = best_path_ + ".tmp";
    fs::copy_file(checkpoint, tmp, fs::copy_options::overwrite_existing);
    fs::rename(tmp, best_path_);
    best_ = r;
  }
  const bool fresh = !fs::exists(csv_);
  fs::create_directories(fs::path(csv_).parent_path());
  std::ofstream out(csv_, std::ios::app);
  if (fresh) out << kCsvHeader << "\n";
  // Shortest round-trip digits: a resumed run ranks against the same values.
  out << fmt::format("{},{},{},{},{},{},{},{},{},{}\n", r.phase, r.iteration, r.frames,
                     r.metrics.rollouts, r.metrics.successes, r.metrics.final_xy_error_m, r.metrics.mpjpe_m,
                     r.metrics.mpjpe_local_m, r.score, r.best ? 1 : 0);
  out.flush();
  if (!out) ThrowError("{}: could not append a row", csv_);
  covered_.insert({r.phase, r.iteration});
  return r;
}

}  // namespace heft
