// Reference motions as the environment consumes them: each has a clean
// (teacher) stream and a raw (student) stream. Mocap clips have raw = clean
// (PMG: "for ordinary mocap clips, S_raw = S_clean").
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "heft/motion/clip.h"

namespace heft {

struct ReferenceMotion {
  std::string name;
  // Teacher stream: rewards, critic, privileged encoder.
  std::shared_ptr<const Clip> clean;
  // Student stream: actor observations. Same object as `clean` when the
  // motion has no separate raw stream.
  std::shared_ptr<const Clip> raw;

  bool paired() const { return raw != clean; }
};

// Checks that a raw stream matches its clean pair: same joint names, body
// names, frame count and fps. Throws heft::Error naming the first mismatch.
void CheckPairedStreams(const Clip& clean, const Clip& raw);

class MotionSet {
 public:
  // Adds a mocap clip (raw falls back to clean). Throws heft::Error if the
  // clip is invalid.
  void Add(std::shared_ptr<const Clip> clean);
  // Adds a paired clip. Throws heft::Error if the streams do not match.
  void AddPair(std::shared_ptr<const Clip> clean, std::shared_ptr<const Clip> raw);

  size_t size() const { return motions_.size(); }
  bool empty() const { return motions_.empty(); }
  const ReferenceMotion& operator[](size_t i) const { return motions_[i]; }
  const std::vector<ReferenceMotion>& motions() const { return motions_; }

 private:
  std::vector<ReferenceMotion> motions_;
};

}  // namespace heft
