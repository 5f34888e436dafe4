// `heft train`, `heft export` and the embedded demo.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace heft::cli {

struct TrainOptions {
  std::string config;
  std::string phase;  // overrides the config's phase when set
  double minutes = 0; // overrides max_minutes when > 0
  std::vector<std::string> overrides;  // TrainConfig "field=value"
};
int TrainCommand(const TrainOptions& options);

struct ExportOptions {
  std::string checkpoint;
  std::string out;
  std::string precision = "fp32";
  // "policy" (heft's checkpoint format), "onnx", or "" (by --out's
  // extension: .onnx is ONNX).
  std::string format;
};
int ExportCommand(const ExportOptions& options);

// `heft checksum FILE...`: one line per file, "<crc64> <size> <path>", the
// CRC-64/XZ and size that a shipped manifest records (heft/rl/shipped_manifest.h).
// With `manifest`: checks every file it lists instead (heft/rl/
// shipped_manifest.h), printing one line per file; a mismatch exits 2.
int ChecksumCommand(const std::vector<std::string>& files, const std::string& manifest);

// `heft checkpoint slim IN --out OUT`: IN without its optimizer state (the
// "optimizer." tensors: Adam's moments, twice the trained parameters), for
// shipping or committing. Everything else is copied as it is; a run resumed
// from OUT starts the moments from zero (and says so).
int CheckpointSlimCommand(const std::string& in, const std::string& out);

struct DemoOptions {
  std::string robot = "g1";
  double teacher_minutes = 18;
  double adapter_minutes = 2;
  double student_minutes = 3;
  std::string run_dir;  // default runs/demo_<robot>
  int clips = 24;
  // The training loads' cap (kg), every phase. The demo's clips have no WPC
  // labels, so each window samples under this global cap (the paper's
  // default, 30 kg, is its "w/o expert" ablation, on a 33 kg G1). A/B at
  // 3M frames, seeds 1 and 2 (docs/training.md): with 10 kg the teacher
  // completed 21/26 and 19/26 of the demo's clips against 18/26 and 7/26
  // with 30 kg, and 16/26 and 13/26 held-out clips against 9/26 and 2/26.
  // The demo evaluates without a load; `heft bench learn` trains to 10 kg too.
  double payload_cap_kg = 10;
};
int TrainDemo(const DemoOptions& options);

struct BenchLearnerOptions {
  std::string robot = "g1";
  double seconds = 10;
  bool paper_networks = false;
};
int BenchLearner(const BenchLearnerOptions& options);

struct BenchLearnOptions {
  std::string robot = "g1";
  // The teacher config (default configs/train/<robot>_teacher.textproto).
  std::string config;
  double minutes = 30;
  bool minutes_given = false;  // --minutes was on the command line
  // A frame budget instead of (or as well as) minutes, for A/B curves.
  long long max_frames = 0;
  double report_minutes = 5;
  // Evaluate every N frames instead (A/B curves whose points line up at the
  // same frames, whatever each arm's frames/s); 0: by --report-minutes.
  long long report_frames = 0;
  double payload_kg = 10;
  int walks = 8;
  // Training and env seed (0: the config's).
  uint64_t seed = 0;
  // Env and torch threads (0: the config's), e.g. 1 to run two arms of an
  // A/B side by side on 2 cores.
  int threads = 0;
  // Seconds of the env-alone measurement.
  double env_seconds = 15;
  // Privileged blocks (root_pos_error, ...) that each report also hides from
  // the encoder (held at their running mean, as a student's adapter cannot
  // recover them) on a second pass over the held-out walks.
  std::vector<std::string> mask_privileged;
  // Run directory (default: a fresh temp dir); a given one resumes.
  std::string run_dir;
};
int BenchLearn(const BenchLearnOptions& options);

}  // namespace heft::cli
