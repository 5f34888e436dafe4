// BVH motion capture files: any skeleton, any channel order. Parsing keeps
// the file's own units and axes; conversion to a HumanMotion scales to
// metres, turns Y-up into Z-up and resamples (default 50 Hz).
#pragma once

#include <string>
#include <vector>

#include "heft/motion/human_motion.h"

namespace heft {

enum class BvhChannel { kXposition, kYposition, kZposition, kXrotation, kYrotation, kZrotation };

struct BvhJoint {
  std::string name;
  int parent = -1;
  double offset[3] = {0, 0, 0};
  std::vector<BvhChannel> channels;
  int first_channel = 0;  // index of this joint's first value in a frame
  bool end_site = false;  // "End Site": no channels, kept for its offset
};

struct BvhMotion {
  std::string source;  // file path, for messages
  std::vector<BvhJoint> joints;
  int num_channels = 0;
  int num_frames = 0;
  double frame_time_s = 0;
  std::vector<double> values;  // [num_frames][num_channels]
};

// Parses BVH text: one or more ROOTs, JOINTs with any subset of the six
// channels in any order, End Sites; then MOTION with "Frames:", "Frame
// Time:" and one frame per non-blank line. `source` names the text in
// messages. Throws heft::Error "SOURCE:LINE: ..." on a truncated file
// (missing MOTION or '}', fewer frames than declared), an unknown channel
// name, a bad number, a frame with the wrong value count or more frames than
// declared.
BvhMotion ParseBvh(const std::string& text, const std::string& source);

// Reads and parses a BVH file. Throws heft::Error naming the path if it
// cannot be read, and as ParseBvh otherwise.
BvhMotion LoadBvhFile(const std::string& path);

// CMU mocap database units: (1 / 0.45) * 2.54 / 100 m (CMU FAQ).
constexpr double kCmuUnitScaleM = 0.0254 / 0.45;

struct BvhImportOptions {
  // Metres per file unit (> 0), or 0 = guess: scale so the rest pose
  // (offsets only) spans 1.7 m along the up axis, End Sites included; if
  // the rest pose spans less than half the first frame's pose (a rest pose
  // that is not upright, as LaFAN1's), the first frame's pose instead.
  // CMU's ASF/AMC units (kept by its BVH conversions) are 1/0.45 inch:
  // kCmuUnitScaleM. Note the CMU skeleton is short in the torso: with that
  // factor 131_01 stands 1.45 m tall to its head End Site with the hips at
  // 0.95 m; the guess gives 0.0701 m/unit and 1.80 m standing.
  double unit_scale_m = 0.0;
  // The file is Y-up (BVH convention): rotate to heft's Z-up, x forward,
  // taking the rest pose's +z (facing) to +x and +x (left) to +y. If false
  // the file is taken as already Z-up, x forward.
  bool y_up = true;
  // Output frame rate; frames are resampled (translations linear, joint
  // rotations slerp, then FK). <= 0 keeps the file's rate.
  double target_fps = 50.0;
};

// Forward kinematics of every joint (End Sites included, named
// "<parent>_end"), unit and axis conversion, resampling. BVH semantics: a
// joint's rotation is R = R_ch1 * R_ch2 * R_ch3 in its listed channel order
// (intrinsic), its translation OFFSET + position channels in the parent
// frame (a root's position channels replace its OFFSET: LaFAN1's files set
// it to the first frame's position); world p = p_parent + R_parent t,
// R = R_parent R. The source rate is
// 1 / Frame Time snapped to a whole number within 0.1%; the output has
// floor(duration * target_fps) + 1 frames at k / target_fps. The motion is
// named after the file (without directory and ".bvh"). Positions are not
// shifted: the file's floor stays at z = 0. Throws heft::Error naming the
// source if there are no joints or frames, or unit_scale_m is negative.
HumanMotion BvhToHumanMotion(const BvhMotion& bvh, const BvhImportOptions& options);

}  // namespace heft
