#include "heft/wpc/trace_plot.h"

#include <algorithm>
#include <cmath>

#include "heft/common/error.h"
#include "heft/common/svg.h"
#include "heft/rl/checkpoint.h"
#include "heft/sim/vector_env.h"

namespace heft {
namespace {

using svg::EscapeXml;
using svg::Num;
using svg::TickStep;

// Figure geometry (px).
constexpr double kWidth = 800, kHeight = 360;
constexpr double kLeft = 64, kRight = 24, kTop = 44, kBottom = 52;

}  // namespace

std::vector<LoadSample> SampleTrainingLoads(const config::EnvConfig& training_config,
                                            std::shared_ptr<const RobotModel> robot, const ReferenceMotion& motion,
                                            std::shared_ptr<const WindowCaps> caps, ExpertPolicy* policy,
                                            const TraceSamplingOptions& options) {
  HEFT_CHECK(robot != nullptr && motion.clean != nullptr);
  if (options.num_envs < 1) ThrowError("trace sampling: num_envs {}: expected >= 1", options.num_envs);
  config::EnvConfig c = training_config;
  c.set_num_envs(options.num_envs);
  c.set_num_threads(std::max(1, options.num_threads));
  c.set_seed(options.seed);
  c.set_initial_progress(Clamp(options.progress, 0.0, 1.0));
  // The motion alone, so every reset stays on it.
  auto set = std::make_shared<MotionSet>();
  if (motion.paired()) {
    set->AddPair(motion.clean, motion.raw);
  } else {
    set->Add(motion.clean);
  }
  VectorEnv env(c, robot, set, std::move(caps));
  HoldPoseExpert hold;
  ExpertPolicy& act = policy ? *policy : hold;
  const int steps = options.steps > 0 ? options.steps : motion.clean->num_frames;
  std::vector<float> actions(static_cast<size_t>(env.num_envs()) * env.num_joints(), 0.0f);
  std::vector<LoadSample> samples;
  samples.reserve(static_cast<size_t>(steps + 1) * env.num_envs());
  auto record = [&] {
    for (int i = 0; i < env.num_envs(); ++i) {
      const PayloadModel& p = env.env(i).payload();
      samples.push_back({p.clip_time_s(), p.target_load_kg()});
    }
  };
  env.Reset();
  record();
  for (int s = 0; s < steps; ++s) {
    act.Act(env, actions.data());
    env.Step(actions.data());
    record();
  }
  return samples;
}

std::string CapTraceSvg(const std::string& motion_name, const std::vector<double>& caps_kg, double window_s,
                        const std::vector<LoadSample>& samples) {
  if (!(window_s > 0) || !std::isfinite(window_s)) ThrowError("cap trace: window_s {}: expected > 0 s", window_s);
  double x_max = std::max<double>(1, caps_kg.size()) * window_s;
  double top_kg = 1;
  for (size_t k = 0; k < caps_kg.size(); ++k) {
    if (!(caps_kg[k] >= 0) || !std::isfinite(caps_kg[k])) {
      ThrowError("cap trace '{}': cap [{}] {} kg: expected a finite value >= 0", motion_name, k, caps_kg[k]);
    }
    top_kg = std::max(top_kg, caps_kg[k]);
  }
  for (size_t i = 0; i < samples.size(); ++i) {
    const LoadSample& s = samples[i];
    if (!(s.t_s >= 0) || !std::isfinite(s.t_s) || !(s.load_kg >= 0) || !std::isfinite(s.load_kg)) {
      ThrowError("cap trace '{}': sample [{}] ({} s, {} kg): expected finite values >= 0", motion_name, i, s.t_s,
                 s.load_kg);
    }
    x_max = std::max(x_max, s.t_s);
    top_kg = std::max(top_kg, s.load_kg);
  }
  // Headroom above the highest value, rounded up to a tick.
  const double y_tick = TickStep(top_kg * 1.15, 7);
  const double y_max = std::ceil(top_kg * 1.15 / y_tick) * y_tick;
  const double plot_w = kWidth - kLeft - kRight, plot_h = kHeight - kTop - kBottom;
  auto x_px = [&](double t) { return kLeft + plot_w * t / x_max; };
  auto y_px = [&](double kg) { return kTop + plot_h * (1.0 - kg / y_max); };

  std::string out = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\" "
      "data-x-max=\"{2}\" data-y-max=\"{3}\" font-family=\"sans-serif\" font-size=\"12\">\n",
      Num(kWidth), Num(kHeight), x_max, y_max);
  out += fmt::format("<title>WPC cap trace: {}</title>\n", EscapeXml(motion_name));
  out += fmt::format("<rect width=\"{}\" height=\"{}\" fill=\"white\"/>\n", Num(kWidth), Num(kHeight));
  out += fmt::format("<rect class=\"plot-area\" x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" "
                     "stroke=\"#444\"/>\n",
                     Num(kLeft), Num(kTop), Num(plot_w), Num(plot_h));
  out += fmt::format("<text x=\"{}\" y=\"24\" text-anchor=\"middle\" font-size=\"14\">{}</text>\n",
                     Num(kLeft + plot_w / 2), EscapeXml(motion_name));

  // Grid and tick labels: y every y_tick kg, x at window boundaries (or
  // every few windows on long clips).
  for (double kg = 0; kg <= y_max + 1e-9; kg += y_tick) {
    out += svg::HorizontalGridLine(kLeft, kLeft + plot_w, y_px(kg), kg);
  }
  const double x_tick = window_s * std::max(1.0, std::ceil(x_max / window_s / 12.0));
  for (double t = 0; t <= x_max + 1e-9; t += x_tick) {
    out += svg::VerticalGridLine(x_px(t), kTop, kTop + plot_h, t);
  }
  out += svg::XAxisTitle(kLeft + plot_w / 2, kHeight - 10, "clip time (s)");
  out += svg::YAxisTitle(16, kTop + plot_h / 2, "load (kg)");

  // Series 1: the cap, a step curve over the windows.
  std::string d;
  for (size_t k = 0; k < caps_kg.size(); ++k) {
    const double y = y_px(caps_kg[k]);
    d += k == 0 ? fmt::format("M{} {}", Num(x_px(0)), Num(y)) : fmt::format(" V{}", Num(y));
    d += fmt::format(" H{}", Num(x_px((k + 1) * window_s)));
  }
  out += fmt::format("<path class=\"cap\" d=\"{}\" fill=\"none\" stroke=\"#1f77b4\" stroke-width=\"2.5\"/>\n", d);
  // Series 2: the sampled loads, one round dot (a tiny segment) each.
  d.clear();
  for (const LoadSample& s : samples) {
    if (!d.empty()) d += ' ';
    d += fmt::format("M{} {}h0.1", Num(x_px(s.t_s)), Num(y_px(s.load_kg)));
  }
  out += fmt::format("<path class=\"load\" d=\"{}\" fill=\"none\" stroke=\"#d62728\" stroke-opacity=\"0.5\" "
                     "stroke-width=\"3\" stroke-linecap=\"round\"/>\n", d);

  // Legend.
  const double lx = kLeft + plot_w - 170, ly = kTop + 14;
  out += svg::LegendEntry(lx, lx + 20, ly, "#1f77b4", "stroke-width=\"2.5\"", lx + 26, "window cap (expert)");
  out += svg::LegendEntry(lx + 8, lx + 12, ly + 18, "#d62728", "stroke-width=\"3\" stroke-linecap=\"round\"", lx + 26,
                          "sampled training load");
  out += "</svg>\n";
  return out;
}

void WriteCapTraceSvg(const std::string& path, const std::string& motion_name, const std::vector<double>& caps_kg,
                      double window_s, const std::vector<LoadSample>& samples) {
  WriteFileAtomically(path, CapTraceSvg(motion_name, caps_kg, window_s, samples));
}

}  // namespace heft
