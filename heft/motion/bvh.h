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

// Parses BVH text. Throws heft::Error "SOURCE:LINE: ..." on a truncated
// file, an unknown channel name, a bad number or a frame with the wrong
// value count.
BvhMotion ParseBvh(const std::string& text, const std::string& source);
BvhMotion LoadBvhFile(const std::string& path);

struct BvhImportOptions {
  // Metres per file unit. CMU's BVH conversion: about 0.45 * 0.0254 / ... ;
  // 0 = guess from the skeleton's standing height (assume 1.7 m).
  double unit_scale_m = 0.0;
  // The file is Y-up (BVH convention): rotate to Z-up, x forward.
  bool y_up = true;
  // Output frame rate; frames are resampled (positions linear, rotations slerp).
  double target_fps = 50.0;
};

// Forward kinematics of every joint (End Sites included, named
// "<parent>_end"), unit and axis conversion, resampling.
HumanMotion BvhToHumanMotion(const BvhMotion& bvh, const BvhImportOptions& options);

}  // namespace heft
