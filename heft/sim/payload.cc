#include "heft/sim/payload.h"

#include <cmath>
#include <fstream>
#include <unordered_map>

#include "heft/common/error.h"

namespace heft {

void WindowCaps::SetMotionCaps(const std::string& motion, std::vector<double> caps_kg) {
  for (size_t i = 0; i < caps_kg.size(); ++i) {
    if (!(caps_kg[i] >= 0.0) || !std::isfinite(caps_kg[i])) {
      ThrowError("payload caps: motion '{}' window {}: cap {} kg is not a finite value >= 0", motion, i,
                 caps_kg[i]);
    }
  }
  caps_[motion] = std::move(caps_kg);
}

double WindowCaps::CapKg(const std::string& motion, int window) const {
  const auto it = caps_.find(motion);
  if (it == caps_.end() || window < 0 || window >= static_cast<int>(it->second.size())) {
    return global_cap_kg_;
  }
  return it->second[window];
}

void CheckCapsFileRobotAndMotions(const config::PayloadCapsFile& file, const std::string& source) {
  if (file.robot().empty()) ThrowError("{}: field robot: empty: expected the robot the caps were labeled on", source);
  std::unordered_map<std::string, int> seen;
  for (int m = 0; m < file.motions_size(); ++m) {
    const std::string& motion = file.motions(m).motion();
    if (motion.empty()) ThrowError("{}: field motions[{}].motion: empty: expected a motion name", source, m);
    if (const auto [it, added] = seen.emplace(motion, m); !added) {
      ThrowError("{}: field motions[{}].motion: value '{}': the motion appears twice (also motions[{}])", source, m,
                 motion, it->second);
    }
  }
}

std::shared_ptr<WindowCaps> LoadWindowCaps(const std::string& path, double global_cap_kg, double window_s,
                                           const std::string& robot) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowError("{}: cannot open the payload caps file", path);
  config::PayloadCapsFile file;
  if (!file.ParseFromIstream(&in)) ThrowError("{}: not a PayloadCapsFile (protobuf parse failed)", path);
  if (file.format_version() != 1) ThrowError("{}: field format_version: {} (expected 1)", path, file.format_version());
  if (std::abs(file.window_s() - window_s) > 1e-9) {
    ThrowError("{}: field window_s: {} differs from the env's payload.window_s {}", path, file.window_s(), window_s);
  }
  CheckCapsFileRobotAndMotions(file, path);
  if (!robot.empty() && file.robot() != robot) {
    ThrowError("{}: field robot: '{}' but the env trains '{}'", path, file.robot(), robot);
  }
  auto caps = std::make_shared<WindowCaps>(global_cap_kg);
  for (int m = 0; m < file.motions_size(); ++m) {
    const auto& mc = file.motions(m);
    for (int w = 0; w < mc.cap_kg_size(); ++w) {
      if (!(mc.cap_kg(w) >= 0.0 && mc.cap_kg(w) <= 200.0)) {
        ThrowError("{}: field motions[{}].cap_kg[{}]: {} kg (motion '{}'): expected [0, 200]", path, m, w, mc.cap_kg(w),
                   mc.motion());
      }
    }
    caps->SetMotionCaps(mc.motion(), std::vector<double>(mc.cap_kg().begin(), mc.cap_kg().end()));
  }
  return caps;
}

PayloadModel::PayloadModel(const config::PayloadConfig& config) : config_(config) {}

double PayloadModel::LoadUpperBound(double cap_kg, double progress, double full_scale_progress) {
  // cap * clip(p / 0.8, 0, 1)
  return cap_kg * Clamp(progress / full_scale_progress, 0.0, 1.0);
}

Vec3 PayloadModel::SampleConeDirection(double cone_rad, Rng& rng) {
  // Uniform on the spherical cap: cos(theta) ~ U(cos(cone), 1).
  const double cos_theta = rng.Uniform(std::cos(cone_rad), 1.0);
  const double sin_theta = std::sqrt(std::max(0.0, 1.0 - cos_theta * cos_theta));
  const double phi = rng.Uniform(0.0, 6.283185307179586);
  return Vec3(sin_theta * std::cos(phi), sin_theta * std::sin(phi), -cos_theta);
}

void PayloadModel::SampleWindow(const WindowCaps& caps, const std::string& motion, int window,
                                double progress, Rng& rng) {
  window_ = window;
  // The EPISODE curriculum (TWIST2+FC) ignores window labels.
  cap_kg_ = config_.curriculum() == config::PayloadConfig::EPISODE ? caps.global_cap_kg() : caps.CapKg(motion, window);
  // Eq. window_load_sample: F ~ U(0, cap * clip(p / 0.8, 0, 1)); labeling
  // and evaluation fix the load instead.
  if (load_override_kg_ >= 0) {
    target_load_kg_ = load_override_kg_;
  } else if (config_.fixed_load_kg() > 0) {
    target_load_kg_ = config_.fixed_load_kg();
  } else {
    target_load_kg_ = rng.Uniform(0.0, LoadUpperBound(cap_kg_, progress, config_.full_scale_progress()));
  }
  left_fraction_ = rng.Uniform(config_.split_min(), config_.split_max());
  const double cone = config_.cone_deg() * 3.14159265358979323846 / 180.0;
  const double weight_n = target_load_kg_ * config_.gravity();
  target_left_ = left_fraction_ * weight_n * SampleConeDirection(cone, rng);
  target_right_ = (1.0 - left_fraction_) * weight_n * SampleConeDirection(cone, rng);
}

void PayloadModel::Reset(const WindowCaps& caps, const std::string& motion, double clip_time_s,
                         double progress, Rng& rng) {
  left_ = right_ = from_left_ = from_right_ = target_left_ = target_right_ = Vec3::Zero();
  target_load_kg_ = 0;
  cap_kg_ = 0;
  window_ = -1;
  clip_time_s_ = clip_time_s;
  if (!config_.enabled()) return;
  SampleWindow(caps, motion, static_cast<int>(std::floor(clip_time_s / config_.window_s())), progress, rng);
  // The first window starts at full target (the start ramp scales it).
  from_left_ = target_left_;
  from_right_ = target_right_;
  change_time_s_ = 0.0;
  Update(caps, motion, clip_time_s, 0.0, progress, rng);
}

void PayloadModel::Update(const WindowCaps& caps, const std::string& motion, double clip_time_s,
                          double since_reset_s, double progress, Rng& rng) {
  clip_time_s_ = clip_time_s;
  if (!config_.enabled()) return;
  const int window = static_cast<int>(std::floor(clip_time_s / config_.window_s()));
  if (window != window_ && config_.curriculum() == config::PayloadConfig::EPISODE) {
    // One load per episode: a new window keeps it.
    window_ = window;
  } else if (window != window_) {
    // Blend from what is applied now (before the ramp factor).
    const double blend_prev = config_.transition_s() > 0
        ? Clamp((since_reset_s - change_time_s_) / config_.transition_s(), 0.0, 1.0) : 1.0;
    from_left_ = from_left_ + (target_left_ - from_left_) * blend_prev;
    from_right_ = from_right_ + (target_right_ - from_right_) * blend_prev;
    SampleWindow(caps, motion, window, progress, rng);
    change_time_s_ = since_reset_s;
  }
  const double blend = config_.transition_s() > 0
      ? Clamp((since_reset_s - change_time_s_) / config_.transition_s(), 0.0, 1.0) : 1.0;
  const double ramp = config_.start_ramp_s() > 0 ? Clamp(since_reset_s / config_.start_ramp_s(), 0.0, 1.0) : 1.0;
  left_ = ramp * (from_left_ + (target_left_ - from_left_) * blend);
  right_ = ramp * (from_right_ + (target_right_ - from_right_) * blend);
}

double PayloadModel::applied_load_kg() const { return (left_.norm() + right_.norm()) / config_.gravity(); }

}  // namespace heft
