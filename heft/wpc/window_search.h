// WPC labels: Algorithm 1 ("Windowed payload-cap labeling", Appendix
// "Windowed Payload Curriculum Details"). Every motion is split into
// non-overlapping windows of T_w seconds; for each window the expert is
// rolled out from the ramp start through the window's end under each
// candidate load, from the top of the grid down, and the first load it
// completes without a termination is the window's cap (0 if none).
//
// Definitions (clips are 50 Hz, frame f at clip time f / fps):
//   window k      clip times [k T_w, (k+1) T_w), i.e. frames [k W, (k+1) W)
//                 with W = T_w * fps; the training sampler uses the same
//                 index, floor(t / T_w) (heft/sim/payload.h).
//   last window   a trailing window shorter than T_w is labeled too when it
//                 holds any time at all (> 1e-6 s): training applies window
//                 floor(t / T_w)'s cap to every control step, and an
//                 unlabeled window would fall back to global_cap_kg (30 kg,
//                 the "w/o expert" ablation). Clip frames lie on the 50 Hz
//                 grid, so such a window has at least one control step.
//   rollout       starts at frame max(0, k W - R), R = ramp_s * fps (the
//                 ramp start, clamped at the clip's start) by
//                 reference-state initialization from the clean stream, and
//                 ends on reaching frame min((k+1) W, last frame): the end
//                 of the window (or clip). It succeeds if no step terminates
//                 (the step that reaches the end included). Reaching the
//                 clip's end is a time-out, not a failure.
//   load          0 at the rollout start, rising linearly to the candidate c
//                 over ramp_s, then held at c to the end; for window 0 the
//                 ramp therefore covers the window's first ramp_s. The force
//                 is c * g, split evenly between the two wrist-roll bodies,
//                 straight down (-z): training's random split and 12 degree
//                 cone are training-time variation, and a deterministic
//                 label needs a deterministic load.
//   env           the expert's training env with observation noise, domain
//                 randomization and pushes off (LabelingEnvConfig), every
//                 motion's clean stream as both reference streams.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "heft/env.pb.h"
#include "heft/motion/motion_set.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/vector_env.h"
#include "heft/wpc/expert.h"

namespace heft {

// Algorithm 1's settings (also recorded in the caps file).
struct SearchSettings {
  // T_w (s); a whole number of control steps.
  double window_s = 5;
  // Candidate loads (kg), strictly descending (Algorithm 1: 30, 25, ..., 0).
  std::vector<double> grid_kg = {30, 25, 20, 15, 10, 5, 0};
  // The load ramp before each window (s); a whole number of control steps.
  double ramp_s = 1;
  enum class Method {
    // Algorithm 1: candidates from the top, the first that survives.
    kLinear,
    // Bisection over the grid, assuming feasibility is monotone in load
    // (a load the expert survives implies it survives every lighter one);
    // at most ceil(log2(n + 1)) rollouts. Equals kLinear when that holds.
    kBisection,
  };
  Method method = Method::kLinear;
};

// Parses a load grid "high:low:step" (kg), e.g. "30:0:5" -> 30, 25, ..., 0.
// Throws heft::Error naming the spec unless: three plain decimal numbers
// (no sign, exponent, inf or nan), step > 0, 0 <= low <= high <= 200 kg
// (LoadWindowCaps' cap range), (high - low) a whole number of steps, and at
// most 1000 candidates.
std::vector<double> ParseLoadGrid(const std::string& spec);

// The "high:low:step" spec of a uniform descending grid; one candidate c
// gives "c:c:1". ParseLoadGrid(FormatLoadGrid(g)) == g for every grid
// ParseLoadGrid returns. Throws heft::Error on an empty or non-uniform grid.
std::string FormatLoadGrid(const std::vector<double>& grid_kg);

const char* MethodName(SearchSettings::Method method);
// "linear" or "bisection"; throws heft::Error naming the value otherwise.
SearchSettings::Method ParseMethod(const std::string& name);

// Checks window_s and ramp_s (positive / non-negative, finite, whole
// numbers of `control_dt` steps) and the grid (1 to 1000 loads in
// [0, 200] kg, strictly descending and uniform, so the caps file can record
// it as high:low:step). Throws heft::Error naming the field.
void ValidateSearchSettings(const SearchSettings& settings, double control_dt);

// Number of non-overlapping windows of a clip whose last frame is at
// `clip_duration_s` (Clip::duration_s()): full windows plus a trailing
// partial one if it is longer than 1e-6 s. 0 for a zero-length clip.
// Throws heft::Error if window_s is not > 0.
int NumWindows(double clip_duration_s, double window_s);

// The frames of one window's rollouts (see the header comment).
struct WindowFrames {
  int first = 0;          // the window's first frame, k W
  int end = 0;            // the frame a rollout must reach
  int rollout_start = 0;  // max(0, first - R)
  int steps() const { return end - rollout_start; }
};

// Frames of window `window` of a clip of `num_frames` frames at `fps`.
// Throws heft::Error if window_s or ramp_s is not a whole number of frames
// or `window` is outside [0, NumWindows).
WindowFrames WindowFrameRange(int num_frames, double fps, double window_s, double ramp_s, int window);

// The rollout env derived from the expert's training env: observation
// noise, domain randomization and pushes off, no episode time limit, the
// payload enabled with an even split, no cone, no window blending, the
// start ramp = settings.ramp_s and window_s = settings.window_s (the load
// itself is set per env). `num_envs` envs on `num_threads` threads.
config::EnvConfig LabelingEnvConfig(const config::EnvConfig& expert_env_config, const SearchSettings& settings,
                                    int num_envs, int num_threads);

// One window's label and what it cost.
struct WindowResult {
  double cap_kg = 0;
  // Rollouts the search needs: for kLinear, Algorithm 1's count (the
  // candidates up to and including the first survivor, all of them if none
  // survives); for kBisection, the rollouts it ran.
  int rollouts = 0;
  // Rollouts actually simulated (batched linear runs whole batches).
  int rollouts_simulated = 0;
  // Control steps simulated, over all simulated rollouts.
  int64_t steps_simulated = 0;
  // Per grid candidate: 1 survived, 0 terminated, -1 not simulated.
  std::vector<int8_t> survived;
};

struct LabelerOptions {
  // Threads stepping the envs. Labels do not depend on it.
  int num_threads = 1;
  // kLinear: candidates simulated side by side per round, from the top of
  // the grid; the search stops after the first round with a survivor.
  // 1 = one at a time (Algorithm 1's order; fewest rollouts), the grid's
  // size or more = all at once (lowest latency; simulates every candidate),
  // 0 = num_threads (one candidate per thread). Labels do not depend on it.
  int candidates_per_round = 0;
  // Polled every 25 control steps of a rollout (when set): once it returns
  // true, Label abandons the window by throwing LabelStopped (the labeler
  // farm's worker stops a window whose lease was revoked).
  std::function<bool()> stop_requested;
};

// Thrown by WindowLabeler::Label when LabelerOptions::stop_requested said so.
struct LabelStopped : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// Runs Algorithm 1 on the windows of a motion set. Candidate j always runs
// in env j of one VectorEnv (one env per grid load), so a rollout sees the
// same env slot, batch size and seed whichever method or round plan asks
// for it: with noise and randomization off it is a function of (motion,
// window, load) alone, and labels are bit-identical across runs, thread
// counts and search plans. Not thread-safe; one labeler per thread.
class WindowLabeler {
 public:
  // `expert_env_config`: the env the expert was trained in (defaults
  // applied; LoadedExpert::env_config). `motions`: their clean streams are
  // the rollouts' references. Throws heft::Error on invalid settings, a
  // motion set with duplicate names, or an env config that does not fit
  // the robot or motions.
  WindowLabeler(const config::EnvConfig& expert_env_config, std::shared_ptr<const RobotModel> robot,
                std::shared_ptr<const MotionSet> motions, std::shared_ptr<ExpertPolicy> expert,
                const SearchSettings& settings, const LabelerOptions& options = {});
  ~WindowLabeler();
  WindowLabeler(const WindowLabeler&) = delete;
  WindowLabeler& operator=(const WindowLabeler&) = delete;

  // Labels `motions` from now on, in the same rollout env (no env is
  // built: a farm worker moves from clip to clip this way). Throws
  // heft::Error as the constructor does; the labeler keeps its motions then.
  void ReplaceMotions(std::shared_ptr<const MotionSet> motions);

  int num_motions() const { return static_cast<int>(names_.size()); }
  const std::string& motion_name(int motion) const { return names_[motion]; }
  // Index of the motion named `name`, or -1.
  int FindMotion(const std::string& name) const;
  // Windows of motion `motion` (NumWindows of its clean clip); aborts on an
  // index outside [0, num_motions()).
  int num_windows(int motion) const;
  // Total windows over all motions.
  int64_t total_windows() const;
  WindowFrames frames(int motion, int window) const;
  const SearchSettings& settings() const { return settings_; }
  const RobotModel& robot() const { return *robot_; }
  // The rollout env's config (LabelingEnvConfig of the expert's) and its
  // motions (every motion's clean stream, also as its raw stream).
  const config::EnvConfig& env_config() const;
  const MotionSet& rollout_motions() const;

  // Labels one window with settings().method. Throws heft::Error naming
  // the motion and window if either is out of range.
  WindowResult Label(int motion, int window);

  // Simulates the grid candidates `candidates` (indices into grid_kg) of
  // one window side by side; returns survived per grid candidate (1, 0,
  // or -1 where not asked) and adds the steps simulated to *steps.
  std::vector<int8_t> RunCandidates(int motion, int window, const std::vector<int>& candidates, int64_t* steps);

 private:
  void CheckWindow(int motion, int window) const;
  // The clean set the rollouts track (every motion's clean stream, also as
  // its raw one) and the motions' names; throws on a duplicate name.
  static std::shared_ptr<MotionSet> CleanSet(const MotionSet& motions, std::vector<std::string>* names);

  std::shared_ptr<const RobotModel> robot_;
  std::vector<std::string> names_;
  SearchSettings settings_;
  LabelerOptions options_;
  std::shared_ptr<ExpertPolicy> expert_;
  std::unique_ptr<VectorEnv> env_;
  std::vector<float> actions_;
  std::vector<uint8_t> active_;
};

// Totals of a labeling run.
struct LabelStats {
  int64_t windows = 0;
  int64_t rollouts = 0;
  int64_t rollouts_simulated = 0;
  int64_t steps_simulated = 0;
  double seconds = 0;
};

// Algorithm 1 over every window of every motion, in motion order, in this
// process: the reference the labeler farm's results must equal. The file
// carries the labeler's settings, its robot and `expert_checkpoint` (a
// path, or a name for a built-in expert). `on_window(motion, window,
// result)` is called after each window when given.
config::PayloadCapsFile LabelAllInProcess(
    WindowLabeler& labeler, const std::string& expert_checkpoint, LabelStats* stats = nullptr,
    const std::function<void(int, int, const WindowResult&)>& on_window = {});

}  // namespace heft
