// The Windowed Payload Curriculum's training-time load model (Sec. WPC,
// Eq. window_load_sample; Appendix "Training sampler and force model").
//
// Each motion is split into non-overlapping windows of T_w seconds. When an
// episode enters window k of motion i, the total two-hand load is sampled
//   F_{i,k} ~ U(0, cap_{i,k} * clip(p / 0.8, 0, 1)),
// split between the wrist-roll links by a random fraction, and applied as a
// force inside a cone around -z. Changes blend linearly over transition_s,
// and the load ramps from zero over start_ramp_s after a reset.
#pragma once

#include <memory>
#include <string>
#include <unordered_map>
#include <vector>

#include "heft/common/math.h"
#include "heft/common/rng.h"
#include "heft/env.pb.h"

namespace heft {

// Per-window payload caps (kg), keyed by motion name. Windows without a
// label use the global cap: the "w/o expert" ablation. Immutable once built;
// safe to share across threads.
class WindowCaps {
 public:
  explicit WindowCaps(double global_cap_kg) : global_cap_kg_(global_cap_kg) {}

  // Sets the caps of one motion, window by window.
  void SetMotionCaps(const std::string& motion, std::vector<double> caps_kg);

  // Cap of window `window` of `motion`.
  double CapKg(const std::string& motion, int window) const;
  double global_cap_kg() const { return global_cap_kg_; }
  bool has_labels() const { return !caps_.empty(); }

 private:
  double global_cap_kg_;
  std::unordered_map<std::string, std::vector<double>> caps_;
};

// The caps file's checks that both training (LoadWindowCaps) and the
// labeler's ValidateCapsFile (heft/wpc/caps_file.h) make: a robot named,
// each motion named and named once. Throws heft::Error naming `source` and
// the field.
void CheckCapsFileRobotAndMotions(const config::PayloadCapsFile& file, const std::string& source);

// Reads a PayloadCapsFile. Throws heft::Error naming the file, field and
// value on a missing or corrupt file, a window length other than
// `window_s`, no robot, a robot other than `robot` (when set), a motion
// without a name or listed twice, or a cap outside [0, 200] kg.
std::shared_ptr<WindowCaps> LoadWindowCaps(const std::string& path, double global_cap_kg, double window_s,
                                           const std::string& robot);

// One environment's payload state. Not thread-safe; one per env.
class PayloadModel {
 public:
  explicit PayloadModel(const config::PayloadConfig& config);

  // Starts an episode of `motion` at clip time `clip_time_s`.
  void Reset(const WindowCaps& caps, const std::string& motion, double clip_time_s,
             double progress, Rng& rng);

  // Advances to clip time `clip_time_s`, `since_reset_s` after the reset;
  // samples a new window's load when the window changes.
  void Update(const WindowCaps& caps, const std::string& motion, double clip_time_s,
              double since_reset_s, double progress, Rng& rng);

  // World-frame forces (N) on the left and right wrist-roll links.
  const Vec3& left_force() const { return left_; }
  const Vec3& right_force() const { return right_; }
  // The current window's sampled total load and cap (kg), and left share.
  double target_load_kg() const { return target_load_kg_; }
  double cap_kg() const { return cap_kg_; }
  double left_fraction() const { return left_fraction_; }
  int window() const { return window_; }
  // Applied total load now (kg), including ramp and blending.
  double applied_load_kg() const;

  // Labeling (Algorithm 1): every window sampled from now on (call it
  // before Reset) carries exactly `load_kg`, instead of the config's
  // fixed_load_kg or Eq. window_load_sample. Unlike fixed_load_kg, 0 here
  // means no load. A negative value returns to the config. The payload must
  // be enabled in the config; split and cone still apply.
  void SetLoadOverrideKg(double load_kg) { load_override_kg_ = load_kg; }
  double load_override_kg() const { return load_override_kg_; }
  // Clip time (s) of the last Reset or Update: the time the current window
  // and load belong to (trace plots pair the two).
  double clip_time_s() const { return clip_time_s_; }

  // Eq. window_load_sample's upper bound: cap * clip(p / p_full, 0, 1).
  static double LoadUpperBound(double cap_kg, double progress, double full_scale_progress);

  // A unit vector uniform in the cone of half-angle cone_rad around -z.
  static Vec3 SampleConeDirection(double cone_rad, Rng& rng);

 private:
  void SampleWindow(const WindowCaps& caps, const std::string& motion, int window, double progress,
                    Rng& rng);

  config::PayloadConfig config_;
  double load_override_kg_ = -1;
  double clip_time_s_ = 0;
  int window_ = -1;
  double target_load_kg_ = 0, cap_kg_ = 0, left_fraction_ = 0.5;
  // Target forces of this window and the forces being blended from.
  Vec3 target_left_ = Vec3::Zero(), target_right_ = Vec3::Zero();
  Vec3 from_left_ = Vec3::Zero(), from_right_ = Vec3::Zero();
  double change_time_s_ = 0;
  Vec3 left_ = Vec3::Zero(), right_ = Vec3::Zero();
};

}  // namespace heft
