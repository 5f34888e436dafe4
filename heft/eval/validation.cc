#include "heft/eval/validation.h"

#include <cmath>
#include <filesystem>
#include <fstream>

#include <fmt/format.h>

#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/eval/csv.h"
#include "heft/eval/policy.h"
#include "heft/eval/rollout.h"
#include "heft/motion/motion_library.h"
#include "heft/rl/checkpoint.h"
#include "heft/sim/tracking_env.h"

namespace heft {
namespace {

namespace fs = std::filesystem;
using config::TrainConfig;
using config::ValidationConfig;

constexpr const char* kCsvHeader =
    "phase,iteration,frames,clips,successes,exy_m,mpjpe_m,mpjpe_local_m,metric,payload_kg,library_crc32,best";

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

CheckpointSelector::CheckpointSelector(const TrainConfig& config) : config_(config) {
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
  try {
    EnvShared::CheckMotions(*motions_, *robot_, config_.env_config().control_dt());
  } catch (const Error& e) {
    ThrowError("validation.motions {}: {}", dir, e.what());
  }
  library_crc_ = fmt::format("{:08x}", Crc32(ReadFileBytes((fs::path(dir) / "index.pb").string())));
  metric_name_ = ValidationConfig::Metric_Name(config_.validation().metric());
  const std::string phase = PhaseName(config_.phase());
  csv_ = (fs::path(config_.run_dir()) / "validation" / (phase + ".csv")).string();
  best_path_ = BestCheckpointPath(config_.run_dir(), config_.phase());
  ReadCsv();
}

CheckpointSelector::~CheckpointSelector() = default;

void CheckpointSelector::ReadCsv() {
  std::ifstream in(csv_);
  std::optional<ValidationRow> last_best;
  if (in) {
    const std::vector<std::string> header = eval_csv::SplitFields(kCsvHeader);
    std::string line;
    int line_number = 0;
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
      // How the row was measured must be how this run measures.
      auto same = [&](int i, const std::string& now) {
        if (f[i] != now) {
          ThrowError("{}: line {}: field {}: value '{}': this run's is '{}' (the rows were measured another way; "
                     "move {} away to start the selection over)",
                     csv_, line_number, header[i], f[i], now, csv_);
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
      same(8, metric_name_);
      if (number(9) != config_.validation().payload_kg()) same(9, fmt::format("{}", config_.validation().payload_kg()));
      same(10, library_crc_);
      r.score = ValidationScore(r.metrics, config_.validation().metric());
      const double best = number(11);
      if (best != 0 && best != 1) ThrowError("{}: line {}: field best: value '{}': expected 0 or 1", csv_, line_number, f[11]);
      r.best = best == 1;
      covered_.insert({r.phase, r.iteration});
      if (r.best) last_best = r;
    }
  }
  const bool best_file = fs::exists(best_path_);
  if (best_file && !last_best) {
    ThrowError("{}: exists, but {} names no best row: restore the rows, or move the checkpoint away to start the "
               "selection over",
               best_path_, fs::exists(csv_) ? csv_ : csv_ + " (missing)");
  }
  if (last_best && !best_file) {
    GetLogger("validation")
        ->warn("{}: names a best checkpoint ({} iteration {}), but {} is missing: the next checkpoint validated "
               "becomes the best",
               csv_, last_best->phase, last_best->iteration, best_path_);
    last_best.reset();
  }
  if (last_best) {
    // The file must be the checkpoint the row names (a sitting killed
    // between a best's row and its rename leaves the older best there).
    const config::CheckpointManifest m = ReadCheckpoint(best_path_).manifest;
    if (PhaseName(m.phase()) != last_best->phase || m.iteration() != last_best->iteration ||
        m.frames() != last_best->frames) {
      GetLogger("validation")
          ->warn("{}: holds {} iteration {}, but the best row of {} is {} iteration {}: the next checkpoint "
                 "validated becomes the best",
                 best_path_, PhaseName(m.phase()), m.iteration(), csv_, last_best->phase, last_best->iteration);
      last_best.reset();
    }
  }
  best_ = last_best;
}

bool CheckpointSelector::Covers(const std::string& phase, int64_t iteration) const {
  return covered_.count({phase, iteration}) > 0;
}

bool CheckpointSelector::has_rows_of(const std::string& phase) const {
  for (const auto& [p, iteration] : covered_) {
    if (p == phase) return true;
  }
  return false;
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
  for (double v : {r.metrics.final_xy_error_m, r.metrics.mpjpe_m, r.metrics.mpjpe_local_m}) {
    if (!std::isfinite(v)) {
      ThrowError("{}: validation on {} gave a non-finite metric ({}): no row written (a resumed run validates it "
                 "again: remove the checkpoint to go on from the one before)",
                 checkpoint, config_.validation().motions(), v);
    }
  }
  r.score = ValidationScore(r.metrics, config_.validation().metric());
  r.best = !best_ || RanksAbove(r, *best_);
  // A new best: copied beside the best file first, its row appended, then
  // renamed over it. A kill or an error before the rename leaves the old
  // best in place (a row that names a file it did not get is caught at the
  // next start, by the file's manifest).
  const std::string tmp = best_path_ + ".tmp";
  if (r.best) {
    try {
      fs::create_directories(fs::path(best_path_).parent_path());
      fs::copy_file(checkpoint, tmp, fs::copy_options::overwrite_existing);
    } catch (const fs::filesystem_error& e) {
      ThrowError("{}: could not copy {} there: {}", tmp, checkpoint, e.what());
    }
  }
  const bool fresh = !fs::exists(csv_) || fs::file_size(csv_) == 0;
  fs::create_directories(fs::path(csv_).parent_path());
  std::ofstream out(csv_, std::ios::app);
  if (fresh) out << kCsvHeader << "\n";
  // Shortest round-trip digits: a resumed run ranks against the same values.
  out << fmt::format("{},{},{},{},{},{},{},{},{},{},{},{}\n", r.phase, r.iteration, r.frames, r.metrics.rollouts,
                     r.metrics.successes, r.metrics.final_xy_error_m, r.metrics.mpjpe_m, r.metrics.mpjpe_local_m,
                     metric_name_, config_.validation().payload_kg(), library_crc_, r.best ? 1 : 0);
  out.flush();
  if (!out) ThrowError("{}: could not append a row", csv_);
  covered_.insert({r.phase, r.iteration});
  if (r.best) {
    try {
      fs::rename(tmp, best_path_);
    } catch (const fs::filesystem_error& e) {
      ThrowError("{}: could not rename {} onto it: {}", best_path_, tmp, e.what());
    }
    best_ = r;
  }
  return r;
}

ValidatedTraining TrainWithValidation(const TrainConfig& config) {
  auto log = GetLogger("validation");
  CheckpointSelector selector(config);
  bool same_phase = false;
  const std::string start = PhaseStartCheckpoint(config, &same_phase);
  // Rows of this phase, and it starts afresh (resume: false, or its own
  // checkpoints gone): they belong to another run and would stand in for
  // this run's checkpoints of the same iterations.
  if (!same_phase && selector.has_rows_of(PhaseName(config.phase()))) {
    ThrowError("{}: rows of {} checkpoints of an earlier run, and this phase starts afresh{}: move the file (and {}) "
               "away",
               selector.csv_path(), PhaseName(config.phase()), config.resume() ? "" : " (resume: false)",
               selector.best_path());
  }
  auto validate = [&](const std::string& path) {
    const ValidationRow row = selector.Validate(path);
    log->info("{}: {}{}", fs::path(path).filename().string(), CheckpointSelector::Describe(row),
              row.best ? fmt::format(" (best so far: {})", selector.best_path()) : "");
  };
  // The start checkpoint: a teacher's student is untrained, so a later
  // phase has nothing to select in it.
  if (!start.empty()) {
    const config::CheckpointManifest m = ReadCheckpoint(start).manifest;
    const bool untrained_student = m.phase() == TrainConfig::TEACHER && config.phase() != TrainConfig::TEACHER;
    if (!untrained_student && !selector.Covers(PhaseName(m.phase()), m.iteration())) validate(start);
  }
  ValidatedTraining out;
  // The phase's own checkpoints are known by their iteration: no need to
  // read one before Validate loads it.
  const std::string phase = PhaseName(config.phase());
  out.train = Train(config, nullptr, [&](const IterationReport& report) {
    if (!report.checkpoint.empty() && !selector.Covers(phase, report.iteration)) validate(report.checkpoint);
  });
  // Train writes a last checkpoint after its loop (the observer has not
  // seen it unless that iteration was a checkpoint iteration).
  if (!out.train.checkpoint.empty() && !selector.Covers(phase, out.train.iterations)) {
    validate(out.train.checkpoint);
  }
  out.best = selector.best();
  out.best_path = selector.best_path();
  out.csv_path = selector.csv_path();
  return out;
}

}  // namespace heft
