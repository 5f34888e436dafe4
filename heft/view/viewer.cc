#include "heft/view/viewer.h"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/text_proto.h"
#include "heft/eval/recording.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/npz.h"
#include "heft/view/http_server.h"
#include "heft/wpc/caps_file.h"

namespace heft {
namespace {

namespace fs = std::filesystem;

// Up to `max` names, comma-separated, with "..." when there are more.
std::string SomeNames(const std::vector<std::string>& names, size_t max = 8) {
  std::string out;
  for (size_t i = 0; i < names.size() && i < max; ++i) out += (i ? ", " : "") + names[i];
  if (names.size() > max) out += fmt::format(", ... ({} in all)", names.size());
  return out;
}

int FindClip(const MotionLibrary& lib, const std::string& name) {
  if (lib.size() == 0) ThrowError("{}: the library holds no clips", lib.dir());
  if (name.empty()) return 0;
  const int i = lib.Find(name);
  if (i < 0) {
    std::vector<std::string> names;
    for (size_t k = 0; k < lib.size(); ++k) names.push_back(lib.entry(k).name);
    ThrowError("{}: --clip '{}': no such clip; the library has {}", lib.dir(), name, SomeNames(names));
  }
  return i;
}

ViewerCaps LoadCaps(const std::string& path, const RobotModel& robot, const std::string& motion) {
  ViewerCaps caps;
  if (path.empty()) return caps;
  const config::PayloadCapsFile file = ReadCapsFile(path);
  if (file.robot() != robot.name()) {
    ThrowError("{}: robot '{}': expected '{}' (the viewed motion's robot)", path, file.robot(), robot.name());
  }
  caps.present = true;
  caps.source = path;
  caps.window_s = file.window_s();
  caps.global_cap_kg = config::PayloadConfig().global_cap_kg();
  for (const auto& m : file.motions()) {
    if (m.motion() == motion) caps.cap_kg.assign(m.cap_kg().begin(), m.cap_kg().end());
  }
  return caps;
}

}  // namespace

ViewSourceKind ClassifyViewSource(const std::string& source) {
  if (fs::is_directory(source)) {
    if (fs::exists(fs::path(source) / "recording.txt")) return ViewSourceKind::kRun;
    if (fs::exists(fs::path(source) / "eval.csv")) {
      ThrowError("{}: an eval run without recorded rollouts: run `heft eval ... --record` to write them", source);
    }
    return ViewSourceKind::kLibrary;
  }
  if (fs::is_regular_file(source) && fs::path(source).extension() == ".npz") return ViewSourceKind::kNpz;
  if (fs::exists(fs::path(source).parent_path() / "eval.csv")) {
    ThrowError("{}: an eval run without recorded rollouts: run `heft eval ... --record` to write them", source);
  }
  ThrowError("{}: expected a motion library directory, an .npz clip, or an eval run directory with "
             "recording.txt (`heft eval --record`)",
             source);
}

ViewerScene BuildViewerScene(const ViewOptions& o,
                             const std::function<std::shared_ptr<const RobotModel>(const std::string&)>& load_robot) {
  ViewerScene scene;
  std::shared_ptr<const RobotModel> robot;
  switch (ClassifyViewSource(o.source)) {
    case ViewSourceKind::kLibrary: {
      auto lib = MotionLibrary::Open(o.source);
      robot = load_robot(o.robot.empty() ? lib->robot() : o.robot);
      const int i = FindClip(*lib, o.clip);
      const ReferenceMotion m = lib->Load(i);
      scene.motion = m.name;
      scene.fps = m.clean->fps;
      scene.tracks.push_back(TrackFromClip(*robot, *m.clean));
      if (m.paired()) {
        ViewerTrack raw = TrackFromClip(*robot, *m.raw);
        raw.label = "raw (VR) stream: " + m.name;
        scene.tracks.push_back(std::move(raw));
      }
      break;
    }
    case ViewSourceKind::kNpz: {
      robot = load_robot(o.robot.empty() ? "g1" : o.robot);
      const Clip clip = ReadNpz(o.source, robot.get());
      scene.motion = clip.name;
      scene.fps = clip.fps;
      scene.tracks.push_back(TrackFromClip(*robot, clip));
      break;
    }
    case ViewSourceKind::kRun: {
      const std::string manifest_path = (fs::path(o.source) / "recording.txt").string();
      const RecordingManifest manifest = ParseRecordingManifest(ReadFileOrThrow(manifest_path), manifest_path);
      if (!o.robot.empty() && o.robot != manifest.robot) {
        ThrowError("--robot '{}': the run {} was recorded on '{}'", o.robot, o.source, manifest.robot);
      }
      robot = load_robot(manifest.robot);
      const std::string csv = (fs::path(o.source) / "recorded_rollouts.csv").string();
      const std::vector<RolloutTrace> rollouts = ParseRecordedRollouts(ReadFileOrThrow(csv), csv);
      if (rollouts.empty()) ThrowError("{}: no recorded rollouts", csv);
      int pick = o.rollout;
      if (pick < 0) {
        pick = 0;
        if (!o.clip.empty()) {
          pick = -1;
          std::vector<std::string> names;
          for (size_t k = 0; k < rollouts.size(); ++k) {
            names.push_back(rollouts[k].motion);
            if (pick < 0 && rollouts[k].motion == o.clip) pick = static_cast<int>(k);
          }
          if (pick < 0) ThrowError("{}: --clip '{}': no rollout of that motion; the run has {}", csv, o.clip,
                                   SomeNames(names));
        }
      }
      if (pick >= static_cast<int>(rollouts.size())) {
        ThrowError("{}: --rollout {}: expected 0..{}", csv, pick, rollouts.size() - 1);
      }
      const RolloutTrace& r = rollouts[pick];
      if (r.num_joints != robot->num_joints()) {
        ThrowError("{}: {} joint columns: expected robot {}'s {}", csv, r.num_joints, robot->name(),
                   robot->num_joints());
      }
      auto lib = MotionLibrary::Open(manifest.motions);
      const ReferenceMotion m = lib->Load(FindClip(*lib, r.motion));
      scene.motion = r.motion;
      scene.fps = m.clean->fps;
      // The reference over the segment's whole horizon (a terminated
      // rollout is shorter; the page holds its last frame).
      const int count = std::min(r.horizon + 1, m.clean->num_frames - r.start_frame);
      scene.tracks.push_back(TrackFromClip(*robot, *m.clean, r.start_frame, count));
      ViewerTrack t = TrackFromQpos(*robot, fmt::format("rollout {}: {} segment {}", pick, r.motion, r.segment),
                                    r.root_pos, r.root_quat, r.joint_pos);
      t.first_clip_frame = r.start_frame;
      t.wrist_force = r.wrist_force;
      t.load_kg = r.load_kg;
      t.completed = r.completed;
      scene.tracks.push_back(std::move(t));
      break;
    }
  }
  scene.robot = ExportViewerRobot(*robot);
  scene.caps = LoadCaps(o.caps, *robot, scene.motion);
  return scene;
}

void ServeViewer(const ViewerScene& scene, const ViewOptions& o, const std::atomic<bool>& stop,
                 const std::function<void(const std::string& url)>& on_ready) {
  // three.js from disk (Debian's libjs-three): the page needs no network.
  const fs::path three = o.three_dir;
  const fs::path three_js = three / "three.min.js";
  const fs::path orbit_js = three / "examples/js/controls/OrbitControls.js";
  for (const fs::path& p : {three_js, orbit_js}) {
    if (!fs::exists(p)) ThrowError("{}: missing: install Debian's libjs-three (scripts/setup)", p.string());
  }
  const std::string three_text = ReadFileOrThrow(three_js.string());
  const std::string orbit_text = ReadFileOrThrow(orbit_js.string());
  const std::string json = SceneJson(scene);
  LocalHttpServer server(o.port, [&](const std::string& path, const std::string&) -> HttpResponse {
    if (path == "/" || path == "/index.html") return {200, "text/html; charset=utf-8", ViewerPageHtml()};
    if (path == "/scene.json") return {200, "application/json", json};
    if (path == "/three/three.min.js") return {200, "text/javascript", three_text};
    if (path == "/three/OrbitControls.js") return {200, "text/javascript", orbit_text};
    return {404, "text/plain; charset=utf-8", "not found\n"};
  });
  on_ready(fmt::format("http://127.0.0.1:{}/", server.port()));
  while (!stop.load()) std::this_thread::sleep_for(std::chrono::milliseconds(100));
}

}  // namespace heft
