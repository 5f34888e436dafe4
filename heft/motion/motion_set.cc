#include "heft/motion/motion_set.h"

#include "heft/common/error.h"

namespace heft {
namespace {

void CheckNames(const char* field, const std::string& clip, const std::vector<std::string>& clean,
                const std::vector<std::string>& raw) {
  const size_t n = std::min(clean.size(), raw.size());
  for (size_t i = 0; i < n; ++i) {
    if (clean[i] != raw[i]) {
      ThrowError("paired clip '{}': {}[{}] differs: clean stream has '{}', raw stream has '{}'", clip,
                 field, i, clean[i], raw[i]);
    }
  }
  if (clean.size() != raw.size()) {
    ThrowError("paired clip '{}': {} count differs: clean stream has {}, raw stream has {}", clip,
               field, clean.size(), raw.size());
  }
}

}  // namespace

void CheckPairedStreams(const Clip& clean, const Clip& raw) {
  CheckNames("joint_names", clean.name, clean.joint_names, raw.joint_names);
  CheckNames("body_names", clean.name, clean.body_names, raw.body_names);
  if (clean.num_frames != raw.num_frames) {
    ThrowError("paired clip '{}': sequence length differs: clean stream has {} frames, raw stream '{}' has {}",
               clean.name, clean.num_frames, raw.name, raw.num_frames);
  }
  if (clean.fps != raw.fps) {
    ThrowError("paired clip '{}': fps differs: clean {} vs raw {}", clean.name, clean.fps, raw.fps);
  }
}

void MotionSet::Add(std::shared_ptr<const Clip> clean) {
  HEFT_CHECK(clean != nullptr);
  clean->Validate();
  ReferenceMotion motion;
  motion.name = clean->name;
  motion.raw = clean;
  motion.clean = std::move(clean);
  motions_.push_back(std::move(motion));
}

void MotionSet::AddPair(std::shared_ptr<const Clip> clean, std::shared_ptr<const Clip> raw) {
  HEFT_CHECK(clean != nullptr && raw != nullptr);
  clean->Validate();
  raw->Validate();
  CheckPairedStreams(*clean, *raw);
  ReferenceMotion motion;
  motion.name = clean->name;
  motion.clean = std::move(clean);
  motion.raw = std::move(raw);
  motions_.push_back(std::move(motion));
}

}  // namespace heft
