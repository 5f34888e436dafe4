#include "heft/wpc/window_search.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <unordered_set>

#include "heft/common/error.h"
#include "heft/sim/env_config.h"
#include "heft/wpc/caps_file.h"

namespace heft {
namespace {

// The largest cap LoadWindowCaps (and payload.global_cap_kg) accepts.
constexpr double kMaxLoadKg = 200.0;
constexpr int kMaxCandidates = 1000;
// Grid loads are kept to a microgram, so "0.3:0:0.1" gives 0.3, 0.2, 0.1, 0
// rather than 0.09999999999999998.
double RoundToMicrogram(double kg) { return std::round(kg * 1e6) / 1e6; }

// A plain decimal number: digits with at most one '.', at least one digit.
bool IsPlainDecimal(const std::string& s) {
  int digits = 0, dots = 0;
  for (char c : s) {
    if (c >= '0' && c <= '9') {
      ++digits;
    } else if (c == '.') {
      ++dots;
    } else {
      return false;
    }
  }
  return digits > 0 && dots <= 1;
}

double ParseGridField(const std::string& spec, const char* field, const std::string& text) {
  if (!text.empty() && text[0] == '-' && IsPlainDecimal(text.substr(1))) {
    ThrowError("load grid '{}': field {}: value {}: expected {}", spec, field, text,
               std::string(field) == "step" ? "> 0 kg" : "a load >= 0 kg");
  }
  if (!IsPlainDecimal(text)) {
    ThrowError("load grid '{}': field {}: value '{}': expected a plain decimal number of kg (e.g. 30:0:5)", spec,
               field, text);
  }
  return std::strtod(text.c_str(), nullptr);
}

// "%.6f" without trailing zeros: 30 -> "30", 2.5 -> "2.5", never an exponent
// (ParseLoadGrid reads plain decimals only).
std::string FormatKg(double kg) {
  std::string s = fmt::format("{:.6f}", kg);
  while (!s.empty() && s.back() == '0') s.pop_back();
  if (!s.empty() && s.back() == '.') s.pop_back();
  return s == "-0" ? "0" : s;
}

// `seconds` as a whole number of steps of `step_s`, or -1.
int WholeSteps(double seconds, double step_s) {
  const double n = seconds / step_s;
  const double r = std::round(n);
  return std::abs(n - r) < 1e-6 && r >= 0 && r < 1e9 ? static_cast<int>(r) : -1;
}

}  // namespace

std::vector<double> ParseLoadGrid(const std::string& spec) {
  std::vector<std::string> fields;
  size_t begin = 0;
  while (true) {
    const size_t colon = spec.find(':', begin);
    fields.push_back(spec.substr(begin, colon == std::string::npos ? std::string::npos : colon - begin));
    if (colon == std::string::npos) break;
    begin = colon + 1;
  }
  if (fields.size() != 3) {
    ThrowError("load grid '{}': expected high:low:step in kg (e.g. 30:0:5), got {} field{}", spec, fields.size(),
               fields.size() == 1 ? "" : "s");
  }
  const double high = ParseGridField(spec, "high", fields[0]);
  const double low = ParseGridField(spec, "low", fields[1]);
  const double step = ParseGridField(spec, "step", fields[2]);
  if (!(step > 0)) ThrowError("load grid '{}': field step: value {}: expected > 0 kg", spec, fields[2]);
  if (high > kMaxLoadKg) {
    ThrowError("load grid '{}': field high: value {}: expected <= {} kg (the largest cap a caps file holds)", spec,
               fields[0], kMaxLoadKg);
  }
  if (high < low) {
    ThrowError("load grid '{}': field high: value {} is below low {}: the grid runs from high down to low", spec,
               fields[0], fields[1]);
  }
  const double intervals = (high - low) / step;
  if (std::floor(intervals + 1e-6) + 1 > kMaxCandidates) {
    ThrowError("load grid '{}': {:.0f} candidates: expected at most {}", spec, std::floor(intervals + 1e-6) + 1,
               kMaxCandidates);
  }
  const double whole = std::round(intervals);
  if (std::abs(intervals - whole) > 1e-6) {
    ThrowError("load grid '{}': field step: value {}: high - low = {} kg is not a whole number of steps", spec,
               fields[2], FormatKg(high - low));
  }
  const int n = static_cast<int>(whole) + 1;
  std::vector<double> grid(n);
  for (int i = 0; i < n; ++i) grid[i] = RoundToMicrogram(high - i * step);
  grid.back() = RoundToMicrogram(low);
  return grid;
}

std::string FormatLoadGrid(const std::vector<double>& grid_kg) {
  if (grid_kg.empty()) ThrowError("load grid: empty: expected at least one candidate load");
  if (grid_kg.size() == 1) return fmt::format("{}:{}:1", FormatKg(grid_kg[0]), FormatKg(grid_kg[0]));
  const double step = RoundToMicrogram(grid_kg[0] - grid_kg[1]);
  for (size_t i = 0; i < grid_kg.size(); ++i) {
    if (!(step > 0) || std::abs(grid_kg[i] - (grid_kg[0] - static_cast<double>(i) * step)) > 1e-6) {
      ThrowError("load grid: candidate [{}] {} kg: the grid is not uniform and descending ({} kg steps from {} kg)", i,
                 grid_kg[i], FormatKg(step), FormatKg(grid_kg[0]));
    }
  }
  return fmt::format("{}:{}:{}", FormatKg(grid_kg[0]), FormatKg(grid_kg.back()), FormatKg(step));
}

const char* MethodName(SearchSettings::Method method) {
  return method == SearchSettings::Method::kBisection ? "bisection" : "linear";
}

SearchSettings::Method ParseMethod(const std::string& name) {
  if (name == "linear") return SearchSettings::Method::kLinear;
  if (name == "bisection") return SearchSettings::Method::kBisection;
  ThrowError("search method '{}': expected linear or bisection", name);
}

void ValidateSearchSettings(const SearchSettings& s, double control_dt) {
  if (!(s.window_s > 0) || !std::isfinite(s.window_s) || WholeSteps(s.window_s, control_dt) < 1) {
    ThrowError("wpc search settings: field window_s: value {}: expected > 0 s and a whole number of {} s control steps",
               s.window_s, control_dt);
  }
  if (!(s.ramp_s >= 0) || !std::isfinite(s.ramp_s) || WholeSteps(s.ramp_s, control_dt) < 0) {
    ThrowError("wpc search settings: field ramp_s: value {}: expected >= 0 s and a whole number of {} s control steps",
               s.ramp_s, control_dt);
  }
  if (s.grid_kg.empty()) ThrowError("wpc search settings: field grid_kg: empty: expected at least one load");
  if (s.grid_kg.size() > static_cast<size_t>(kMaxCandidates)) {
    ThrowError("wpc search settings: field grid_kg: {} candidates: expected at most {}", s.grid_kg.size(),
               kMaxCandidates);
  }
  for (size_t i = 0; i < s.grid_kg.size(); ++i) {
    const double c = s.grid_kg[i];
    if (!(c >= 0 && c <= kMaxLoadKg)) {
      ThrowError("wpc search settings: field grid_kg[{}]: value {}: expected a load in [0, {}] kg", i, c, kMaxLoadKg);
    }
    if (i > 0 && !(c < s.grid_kg[i - 1])) {
      ThrowError("wpc search settings: field grid_kg[{}]: value {}: expected below grid_kg[{}] = {} (descending)", i, c,
                 i - 1, s.grid_kg[i - 1]);
    }
  }
  // The caps file records the grid as high:low:step.
  try {
    FormatLoadGrid(s.grid_kg);
  } catch (const Error& e) {
    ThrowError("wpc search settings: field grid_kg: {}", e.what());
  }
}

int NumWindows(double clip_duration_s, double window_s) {
  if (!(window_s > 0) || !std::isfinite(window_s)) ThrowError("window_s {} s: expected > 0", window_s);
  if (!(clip_duration_s > 1e-6)) return 0;
  const int full = static_cast<int>(std::floor(clip_duration_s / window_s + 1e-9));
  return clip_duration_s - full * window_s > 1e-6 ? full + 1 : full;
}

WindowFrames WindowFrameRange(int num_frames, double fps, double window_s, double ramp_s, int window) {
  const int w = WholeSteps(window_s * fps, 1.0);
  const int r = WholeSteps(ramp_s * fps, 1.0);
  if (w < 1) ThrowError("window_s {} s: expected a whole number (>= 1) of {} Hz frames", window_s, fps);
  if (r < 0) ThrowError("ramp_s {} s: expected a whole number of {} Hz frames", ramp_s, fps);
  const int last = std::max(0, num_frames - 1);
  // Integer form of NumWindows: full windows plus a partial one.
  const int windows = last / w + (last % w > 0 ? 1 : 0);
  if (window < 0 || window >= windows) {
    ThrowError("window {}: out of range: a clip of {} frames has {} windows of {} s", window, num_frames, windows,
               window_s);
  }
  WindowFrames f;
  f.first = window * w;
  f.end = std::min((window + 1) * w, last);
  f.rollout_start = std::max(0, f.first - r);
  return f;
}

config::EnvConfig LabelingEnvConfig(const config::EnvConfig& expert_env_config, const SearchSettings& settings,
                                    int num_envs, int num_threads) {
  config::EnvConfig c = expert_env_config;
  // Appendix: "observation noise and domain randomization disabled during
  // labeling"; pushes are randomization too (and are off with it).
  c.mutable_observation_noise()->set_enabled(false);
  c.mutable_randomization()->set_enabled(false);
  c.mutable_randomization()->set_push_max_linear_mps(0.0);
  c.mutable_randomization()->set_push_max_angular_rps(0.0);
  // A rollout ends at its window's end, never on the training time limit.
  c.mutable_termination()->set_max_episode_s(1e6);
  // Algorithm 1's "completes with no termination" is under the paper's
  // terminations (an expert trained with a horizontal-error term labels
  // the same caps as one without).
  UsePaperTerminations(&c);
  auto* p = c.mutable_payload();
  p->set_enabled(true);
  p->clear_caps_file();
  p->set_fixed_load_kg(0.0);  // the load is set per env (SetPayloadLoadOverrideKg)
  p->set_global_cap_kg(settings.grid_kg.empty() ? 0.0 : settings.grid_kg.front());
  p->set_split_min(0.5);
  p->set_split_max(0.5);
  p->set_cone_deg(0.0);
  p->set_transition_s(0.0);
  p->set_start_ramp_s(settings.ramp_s);
  p->set_window_s(settings.window_s);
  c.set_initial_progress(1.0);
  c.set_num_envs(num_envs);
  c.set_num_threads(num_threads);
  c.set_seed(1);
  return c;
}

WindowLabeler::WindowLabeler(const config::EnvConfig& expert_env_config, std::shared_ptr<const RobotModel> robot,
                             std::shared_ptr<const MotionSet> motions, std::shared_ptr<ExpertPolicy> expert,
                             const SearchSettings& settings, const LabelerOptions& options)
    : robot_(std::move(robot)), settings_(settings), options_(options), expert_(std::move(expert)) {
  HEFT_CHECK(robot_ != nullptr && motions != nullptr && expert_ != nullptr);
  ValidateSearchSettings(settings_, expert_env_config.control_dt());
  if (options_.num_threads < 1) ThrowError("labeler: num_threads {}: expected >= 1", options_.num_threads);
  if (options_.candidates_per_round < 0) {
    ThrowError("labeler: candidates_per_round {}: expected >= 0 (0 = one per thread)", options_.candidates_per_round);
  }
  auto clean = CleanSet(*motions, &names_);
  const int n = static_cast<int>(settings_.grid_kg.size());
  const config::EnvConfig c = LabelingEnvConfig(expert_env_config, settings_, n, options_.num_threads);
  ValidateEnvConfig(c, "labeling env config");
  env_ = std::make_unique<VectorEnv>(c, robot_, clean);
  actions_.assign(static_cast<size_t>(n) * robot_->num_joints(), 0.0f);
  active_.assign(n, 0);
  // Candidate j always runs in env j.
  for (int j = 0; j < n; ++j) env_->env(j).SetPayloadLoadOverrideKg(settings_.grid_kg[j]);
}

WindowLabeler::~WindowLabeler() = default;

std::shared_ptr<MotionSet> WindowLabeler::CleanSet(const MotionSet& motions, std::vector<std::string>* names) {
  // The expert tracks the clean stream: both reference streams are clean.
  auto clean = std::make_shared<MotionSet>();
  std::unordered_set<std::string> seen;
  names->clear();
  for (const auto& m : motions.motions()) {
    if (!seen.insert(m.name).second) {
      ThrowError("labeler: motion '{}' appears twice in the motion set; caps are keyed by motion name", m.name);
    }
    names->push_back(m.name);
    clean->Add(m.clean);
  }
  return clean;
}

void WindowLabeler::ReplaceMotions(std::shared_ptr<const MotionSet> motions) {
  HEFT_CHECK(motions != nullptr);
  std::vector<std::string> names;
  auto clean = CleanSet(*motions, &names);
  env_->ReplaceMotions(std::move(clean));  // checks them first
  names_ = std::move(names);
}

const config::EnvConfig& WindowLabeler::env_config() const { return env_->shared().config; }

const MotionSet& WindowLabeler::rollout_motions() const { return *env_->shared().motions; }

int WindowLabeler::FindMotion(const std::string& name) const {
  const auto it = std::find(names_.begin(), names_.end(), name);
  return it == names_.end() ? -1 : static_cast<int>(it - names_.begin());
}

int WindowLabeler::num_windows(int motion) const {
  HEFT_CHECK(motion >= 0 && motion < num_motions());
  return NumWindows(env_->shared().motions->motions()[motion].clean->duration_s(), settings_.window_s);
}

int64_t WindowLabeler::total_windows() const {
  int64_t total = 0;
  for (int m = 0; m < num_motions(); ++m) total += num_windows(m);
  return total;
}

void WindowLabeler::CheckWindow(int motion, int window) const {
  if (motion < 0 || motion >= num_motions()) {
    ThrowError("labeler: motion {}: out of range: the motion set has {} motions", motion, num_motions());
  }
  if (window < 0 || window >= num_windows(motion)) {
    ThrowError("labeler: motion '{}' window {}: out of range: the motion has {} windows of {} s", names_[motion],
               window, num_windows(motion), settings_.window_s);
  }
}

WindowFrames WindowLabeler::frames(int motion, int window) const {
  CheckWindow(motion, window);
  const Clip& clip = *env_->shared().motions->motions()[motion].clean;
  return WindowFrameRange(clip.num_frames, clip.fps, settings_.window_s, settings_.ramp_s, window);
}

std::vector<int8_t> WindowLabeler::RunCandidates(int motion, int window, const std::vector<int>& candidates,
                                                 int64_t* steps) {
  const WindowFrames f = frames(motion, window);
  const int n = env_->num_envs();
  std::vector<int8_t> survived(n, -1);
  std::fill(active_.begin(), active_.end(), 0);
  int live = 0;
  for (int j : candidates) {
    HEFT_CHECK(j >= 0 && j < n && !active_[j], "candidate {} of {}", j, n);
    env_->ResetEnv(j, motion, f.rollout_start);
    active_[j] = 1;
    ++live;
  }
  const uint8_t* terminated = env_->terminated();
  const uint8_t* truncated = env_->truncated();
  for (int s = 1; s <= f.steps() && live > 0; ++s) {
    if (s % 25 == 0 && options_.stop_requested && options_.stop_requested()) {
      throw LabelStopped(fmt::format("motion {} window {}: stopped at step {} of {}", names_[motion], window, s,
                                     f.steps()));
    }
    expert_->Act(*env_, actions_.data(), active_.data());
    env_->Step(actions_.data(), active_.data());
    if (steps) *steps += live;
    for (int j = 0; j < n; ++j) {
      if (!active_[j]) continue;
      if (terminated[j]) {
        survived[j] = 0;
      } else if (s == f.steps()) {
        survived[j] = 1;
      } else {
        // The only time-out left is the clip's end, which is the last step.
        // Anything else is a bad env or clip: an error the caller reports
        // (a farm worker sends it to the coordinator), not an abort.
        if (truncated[j]) {
          ThrowError("labeler: motion {} window {}: rollout {} timed out at step {} of {} (only the clip's end, "
                     "the last step, may end a rollout early)",
                     names_[motion], window, j, s, f.steps());
        }
        continue;
      }
      active_[j] = 0;
      --live;
    }
  }
  return survived;
}

WindowResult WindowLabeler::Label(int motion, int window) {
  CheckWindow(motion, window);
  const auto& grid = settings_.grid_kg;
  const int n = static_cast<int>(grid.size());
  WindowResult r;
  r.survived.assign(n, -1);
  auto run = [&](const std::vector<int>& candidates) {
    const auto s = RunCandidates(motion, window, candidates, &r.steps_simulated);
    for (int j : candidates) r.survived[j] = s[j];
    r.rollouts_simulated += static_cast<int>(candidates.size());
  };
  // Algorithm 1 initializes the cap to 0: it stays 0 if nothing survives.
  r.cap_kg = 0.0;
  if (settings_.method == SearchSettings::Method::kLinear) {
    const int per_round =
        std::min(n, options_.candidates_per_round > 0 ? options_.candidates_per_round : options_.num_threads);
    r.rollouts = n;
    for (int first = 0; first < n; first += per_round) {
      std::vector<int> round;
      for (int j = first; j < std::min(n, first + per_round); ++j) round.push_back(j);
      run(round);
      // The first survivor from the top is the cap, exactly as running the
      // round's candidates one by one would find it.
      const auto hit = std::find_if(round.begin(), round.end(), [&](int j) { return r.survived[j] == 1; });
      if (hit != round.end()) {
        r.cap_kg = grid[*hit];
        r.rollouts = *hit + 1;
        break;
      }
    }
  } else {
    // Feasibility monotone in load: along the descending grid, failures
    // come first, then survivors; find the first survivor in [lo, hi)
    // (hi = n: none survives).
    int lo = 0, hi = n;
    while (lo < hi) {
      const int mid = lo + (hi - lo) / 2;
      run({mid});
      if (r.survived[mid] == 1) {
        hi = mid;
      } else {
        lo = mid + 1;
      }
    }
    if (lo < n) r.cap_kg = grid[lo];
    r.rollouts = r.rollouts_simulated;
  }
  return r;
}

config::PayloadCapsFile LabelAllInProcess(WindowLabeler& labeler, const std::string& expert_checkpoint,
                                          LabelStats* stats,
                                          const std::function<void(int, int, const WindowResult&)>& on_window) {
  const auto start = std::chrono::steady_clock::now();
  const SearchSettings& s = labeler.settings();
  config::PayloadCapsFile file = MakeCapsFileHeader(s, labeler.robot().name(), expert_checkpoint);
  LabelStats total;
  for (int m = 0; m < labeler.num_motions(); ++m) {
    auto* mc = file.add_motions();
    mc->set_motion(labeler.motion_name(m));
    for (int w = 0; w < labeler.num_windows(m); ++w) {
      const WindowResult r = labeler.Label(m, w);
      mc->add_cap_kg(r.cap_kg);
      ++total.windows;
      total.rollouts += r.rollouts;
      total.rollouts_simulated += r.rollouts_simulated;
      total.steps_simulated += r.steps_simulated;
      if (on_window) on_window(m, w, r);
    }
  }
  total.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats) *stats = total;
  return file;
}

}  // namespace heft
