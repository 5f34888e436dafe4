// `heft view RUN_OR_CLIP`: builds a ViewerScene from a motion library (+ a
// clip name), an .npz clip, or an eval run directory with recorded
// rollouts (heft/eval/recording.h), and serves the viewer page on
// 127.0.0.1: the reference and a rollout side by side, drawn from the MJCF
// primitives with three.js (Debian's libjs-three, served from disk; no
// network), payload arrows on the wrists, the current window's cap, a time
// slider and play/pause.
#pragma once

#include <atomic>
#include <functional>
#include <string>

#include "heft/robot/robot_model.h"
#include "heft/view/scene.h"

namespace heft {

struct ViewOptions {
  std::string source;    // library dir, .npz file, or eval run dir
  std::string clip;      // library: clip name (default: the first); run: motion of the rollout to show
  int rollout = -1;      // run: rollout index (default: the first of `clip`, or 0)
  std::string caps;      // optional caps file (.pb)
  std::string robot;     // g1 | l7 | a RobotSpec path; default: the library's / the run's (npz: g1)
  int port = 8765;       // 0 = a free port
  bool open_browser = true;
  std::string three_dir = "/usr/share/javascript/three";
};

// Where the viewer's source comes from, resolved from ViewOptions.
enum class ViewSourceKind { kLibrary, kNpz, kRun };
ViewSourceKind ClassifyViewSource(const std::string& source);

// Builds the scene. `load_robot` maps a robot name or spec path to a
// RobotModel (the CLI passes configs/robots lookup). Throws heft::Error
// naming the path on: a source that is none of the three kinds, a clip or
// rollout that does not exist (listing what does), a robot mismatch, or a
// caps file that does not validate or is for another robot.
ViewerScene BuildViewerScene(const ViewOptions& options,
                             const std::function<std::shared_ptr<const RobotModel>(const std::string&)>& load_robot);

// The page (HTML + JS), self-contained but for /three/three.min.js and
// /three/OrbitControls.js.
const std::string& ViewerPageHtml();

// Serves `scene` until `stop` is set: / (the page), /scene.json,
// /three/three.min.js, /three/OrbitControls.js (from options.three_dir).
// Calls `on_ready(url)` once listening (the CLI prints it and opens a
// browser). Throws heft::Error if three.js is missing from three_dir (the
// message names the package, libjs-three) or the port cannot be bound.
void ServeViewer(const ViewerScene& scene, const ViewOptions& options, const std::atomic<bool>& stop,
                 const std::function<void(const std::string& url)>& on_ready);

}  // namespace heft
