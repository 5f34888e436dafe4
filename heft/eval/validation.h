// Checkpoint selection on held-out clips (TrainConfig.validation): every
// checkpoint a phase writes is rolled out on clips the run never trains on,
// and the best so far is kept as run_dir/best/<phase>.ckpt (an atomic copy).
// Each evaluation is a row of run_dir/validation/<phase>.csv, which also
// carries the best across a resumed run's sittings. A row records how it was
// measured (metric, load, the clips' index CRC): rows measured another way
// are an error, not silently ranked together.
//
// Ranking: more completed clips first (a fall outranks any drift), then the
// lower ValidationConfig.metric. The policy is the checkpoint's deployable
// student + adapter (ADAPTER and STUDENT checkpoints) or its teacher
// (TEACHER), deterministic, without randomization, pushes or observation
// noise.
#pragma once

#include <memory>
#include <optional>
#include <set>
#include <string>

#include "heft/eval/metrics.h"
#include "heft/motion/motion_set.h"
#include "heft/rl/trainer.h"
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
  // Opens config.validation().motions (every clip; it must fit the env's
  // robot and control rate) and reads the phase's validation CSV if there
  // is one. Throws heft::Error naming the library, or the CSV's line, field
  // and value: a malformed row, a row measured with another metric, load or
  // clip library, or a best checkpoint file that no row names. Nothing
  // stored is changed by a throw.
  explicit CheckpointSelector(const config::TrainConfig& config);
  ~CheckpointSelector();

  // Evaluates `checkpoint` and appends its row; copies it to the best path
  // when it ranks above the best so far (or there is none: no row yet, or
  // the best file was lost). Throws heft::Error naming the checkpoint if a
  // metric is not finite (no row is written then).
  ValidationRow Validate(const std::string& checkpoint);

  // Whether a checkpoint of `phase` at `iteration` has a row already.
  bool Covers(const std::string& phase, int64_t iteration) const;
  // Whether the CSV holds a row of a `phase` checkpoint.
  bool has_rows_of(const std::string& phase) const;

  const std::optional<ValidationRow>& best() const { return best_; }
  const std::string& csv_path() const { return csv_; }
  const std::string& best_path() const { return best_path_; }

  // "8/8 clips, e_XY 0.440 m, MPJPE 0.310 m (local 0.0610 m)".
  static std::string Describe(const ValidationRow& row);

 private:
  void ReadCsv();

  config::TrainConfig config_;
  std::shared_ptr<const RobotModel> robot_;
  std::shared_ptr<const MotionSet> motions_;
  std::string csv_, best_path_, library_crc_, metric_name_;
  std::optional<ValidationRow> best_;
  std::set<std::pair<std::string, int64_t>> covered_;
};

// True when `a` ranks above `b` (more successes, then a lower score).
bool RanksAbove(const ValidationRow& a, const ValidationRow& b);

// The ValidationConfig metric of `m`.
double ValidationScore(const EvalMetrics& m, config::ValidationConfig::Metric metric);

struct ValidatedTraining {
  TrainResult train;
  std::optional<ValidationRow> best;
  std::string best_path, csv_path;
};

// Train(config) with each checkpoint it writes validated (`heft train` with
// a validation set). Also validated: the checkpoint the phase starts from
// when it holds a trained student (a STUDENT phase may never beat its
// adapter, so its best may be that ADAPTER checkpoint), and one a killed
// sitting wrote and never validated; never one checkpoint twice. Throws
// heft::Error as Train and CheckpointSelector do, and when a phase that
// starts afresh (resume: false, or its checkpoints gone) finds rows of its
// phase from an earlier run.
ValidatedTraining TrainWithValidation(const config::TrainConfig& config);

}  // namespace heft
