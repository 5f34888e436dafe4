// Checkpoint selection on held-out clips (TrainConfig.validation): every
// checkpoint a phase writes is rolled out on clips the run never trains on,
// and the best so far is kept as run_dir/best/<phase>.ckpt (an atomic copy).
// Each evaluation is a row of run_dir/validation/<phase>.csv, which also
// carries the best across a resumed run's sittings.
//
// Ranking: more completed clips first (a fall outranks any drift), then the
// lower ValidationConfig.metric. The policy is the checkpoint's deployable
// student + adapter (ADAPTER and STUDENT phases) or its teacher (TEACHER),
// deterministic, without randomization, pushes or observation noise.
#pragma once

#include <memory>
#include <optional>
#include <set>
#include <string>

#include "heft/eval/metrics.h"
#include "heft/motion/motion_set.h"
#include "heft/robot/robot_model.h"
#include "heft/train.pb.h"

namespace heft {

struct ValidationRow {
  std::string phase;  // the checkpoint's own phase ("adapter", ...)
  int64_t iteration = 0;
  int64_t frames = 0;
  EvalMetrics metrics;
  double score = 0;  // the ranked metric
  bool best = false;  // the best so far when it was evaluated
};

class CheckpointSelector {
 public:
  // Opens config.validation().motions (every clip; it must be for the env's
  // robot) and reads the phase's validation CSV if there is one. Throws
  // heft::Error naming the library or CSV (file, line, field) on a problem;
  // an existing CSV is never overwritten.
  explicit CheckpointSelector(const config::TrainConfig& config);
  ~CheckpointSelector();

  // Evaluates `checkpoint` and appends its row; copies it to the best path
  // when it ranks above every row so far (or the best file is missing).
  ValidationRow Validate(const std::string& checkpoint);

  // Whether a checkpoint of `phase` at `iteration` has a row already.
  bool Covers(const std::string& phase, int64_t iteration) const;

  const std::optional<ValidationRow>& best() const { return best_; }
  const std::string& csv_path() const { return csv_; }
  const std::string& best_path() const { return best_path_; }

  // "8/8 clips, e_XY 0.44 m, MPJPE 0.31 m (local 0.061 m)".
  static std::string Describe(const ValidationRow& row);

 private:
  void ReadCsv();

  config::TrainConfig config_;
  std::shared_ptr<const RobotModel> robot_;
  std::shared_ptr<const MotionSet> motions_;
  std::string csv_, best_path_;
  std::optional<ValidationRow> best_;
  std::set<std::pair<std::string, int64_t>> covered_;
};

// True when `a` ranks above `b` (more successes, then a lower score).
bool RanksAbove(const ValidationRow& a, const ValidationRow& b);

// The ValidationConfig metric of `m`.
double ValidationScore(const EvalMetrics& m, config::ValidationConfig::Metric metric);

}  // namespace heft
