// `heft motion` subcommands.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace heft::cli {

struct MotionImportOptions {
  std::vector<std::string> files;
  std::string robot = "g1";
  std::string out;
  bool overwrite = false;
  std::string retarget_config;  // "": the configs/retarget map that fits the skeleton (printed)
  double unit_scale = 0.0;      // BVH metres per unit; 0 = from the skeleton
  std::string csv_config;
  double csv_fps = 0.0;
};
int MotionImport(const MotionImportOptions& options);
int MotionRetarget(const MotionImportOptions& options);

struct MotionPairOptions {
  std::string in, out, vr_config;
  uint64_t seed = 1;
  bool overwrite = false;
};
int MotionPair(const MotionPairOptions& options);

struct MotionReconstructOptions {
  std::string in, out, config;
  // The rig's latency (frames); -1: the config's latency_frames.
  int latency_frames = -1;
  bool overwrite = false;
};
int MotionReconstruct(const MotionReconstructOptions& options);

struct MotionGenerateOptions {
  std::string robot = "g1";
  std::string out;
  int count = 100;
  uint64_t seed = 1;
  bool slow_walks = false;
  // Every kind in turn instead of by its share (ProceduralSpecs).
  bool stratified = false;
  bool overwrite = false;
};
int MotionGenerate(const MotionGenerateOptions& options);

struct MotionSplitOptions {
  std::string in, out;
  int dynamic_k = 100;
  int random_n = 100;
  uint64_t seed = 1;
  bool overwrite = false;
};
int MotionSplit(const MotionSplitOptions& options);

struct MotionMergeOptions {
  std::vector<std::string> in;
  std::string out;
  bool overwrite = false;
  std::string split;  // empty: each clip keeps its split
};
// Copies every clip of the `in` libraries (same robot, fps, joints and
// bodies; pairs stay pairs, sources and splits kept) into one library at
// `out` (`split`: relabels every clip). Throws heft::Error naming the library on a mismatch, and the clip
// on a name that two inputs share; `out` may not be one of the inputs.
int MotionMerge(const MotionMergeOptions& options);

int MotionStats(const std::string& library);
int MotionInspect(const std::string& path, const std::string& clip, const std::string& robot);
int MotionExport(const std::string& library, const std::string& clip, const std::string& out);

struct BenchMotionOptions {
  std::string robot = "g1";
  int clips = 10000;
  std::string dir;
  // The BVH file to retarget (empty: the CMU clip 131_01 heft ships in
  // data/mocap/cmu, if present).
  std::string bvh;
};
int BenchMotion(const BenchMotionOptions& options);

struct BenchReconstructOptions {
  // Simulator seeds per clip and strength.
  int seeds = 3;
  // The first simulator seed (seeds first_seed .. first_seed + seeds - 1):
  // the figures are reported on 1-3, the estimator was tuned on 101-110.
  int first_seed = 1;
  // ReconstructionConfig text proto (empty: the defaults).
  std::string config;
  // Procedural clips per robot.
  int procedural = 8;
  // The real BVH (empty: CMU 131_01 as heft ships it in data/mocap/cmu;
  // the mocap group is skipped when absent).
  std::string bvh;
  // Also print one line per clip (group, clip, seed, raw and reconstructed
  // drift and MPJPE, trusted).
  bool per_clip = false;
  // With a directory: one CSV per clip, group and seed
  // (ROBOT_KIND_STRENGTHx_CLIP_sSEED.csv) with the per-frame trace of the
  // reconstruction (clean, raw and reconstructed root xy, the correction,
  // stance candidates and anchors, the clean contacts). The correction,
  // heading, candidates and anchors are on the raw stream's frames (before
  // the latency shift), the root positions on the output's.
  std::string trace_dir;
  // The latency the reconstruction is given (ReconstructionConfig.
  // latency_frames, overriding --config's): -1 --config's if it sets one,
  // else the simulator's (VrArtifactConfig.latency_frames, as a rig's
  // calibration would measure it); 0 none (uncompensated).
  int latency_frames = -1;
};
int BenchReconstruct(const BenchReconstructOptions& options);

}  // namespace heft::cli
