// The viewer's data: geoms and FK poses as JSON, scenes from libraries,
// .npz clips and recorded eval runs, caps, bad input, the loopback server.
#include "heft/view/scene.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "heft/eval/recording.h"
#include "heft/eval/rollout.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/npz.h"
#include "heft/view/http_server.h"
#include "heft/view/viewer.h"
#include "heft/wpc/caps_file.h"
#include "tests/sim/sim_test_util.h"

namespace heft {
namespace {

using testing::ErrorOf;
using testing::LoadRobot;
using testing::TempDir;
using json = nlohmann::json;

std::shared_ptr<const RobotModel> ByName(const std::string& name) { return LoadRobot(name); }

// A library holding the squat-and-sway clip (2 s, 101 frames).
std::string WriteLibrary(const TempDir& dir, const RobotModel& robot, const Clip& clip) {
  const std::string lib = dir.File("lib");
  MotionLibraryWriter w(lib, robot.name(), robot.joint_names(), clip.body_names, clip.fps);
  w.Add(clip, nullptr, "test");
  w.Finish();
  return lib;
}

bool AllFinite(const json& array) {
  for (const auto& v : array) {
    if (!v.is_number() || !std::isfinite(v.get<double>())) return false;
  }
  return true;
}

TEST(SceneJson, HoldsEveryGeomAndFiniteBodyPosesForEveryClipFrame) {
  auto robot = LoadRobot("g1");
  const Clip clip = MakeSquatSwayClip(*robot, 2.0);
  ViewerScene scene;
  scene.robot = ExportViewerRobot(*robot);
  scene.motion = clip.name;
  scene.tracks.push_back(TrackFromClip(*robot, clip));
  const json j = json::parse(SceneJson(scene));

  const mjModel* m = robot->model();
  ASSERT_EQ(j["robot"]["geoms"].size(), static_cast<size_t>(m->ngeom));
  ASSERT_EQ(j["robot"]["bodies"].size(), static_cast<size_t>(m->nbody));
  for (int g = 0; g < m->ngeom; ++g) {
    const json& geom = j["robot"]["geoms"][g];
    EXPECT_EQ(geom["body"].get<int>(), m->geom_bodyid[g]);
    EXPECT_EQ(geom["size"].size(), 3u);
    EXPECT_NEAR(geom["size"][0].get<double>(), m->geom_size[3 * g], 1e-5);
    EXPECT_EQ(geom["quat"].size(), 4u);
  }
  EXPECT_EQ(j["robot"]["geoms"][robot->floor_geom_id()]["type"], "plane");
  EXPECT_EQ(j["robot"]["payload_bodies"], json(robot->payload_body_ids()));

  const json& t = j["tracks"][0];
  ASSERT_EQ(t["frames"].get<int>(), clip.num_frames);
  ASSERT_EQ(t["body_pos"].size(), static_cast<size_t>(clip.num_frames) * m->nbody * 3);
  ASSERT_EQ(t["body_quat"].size(), static_cast<size_t>(clip.num_frames) * m->nbody * 4);
  EXPECT_TRUE(AllFinite(t["body_pos"]));
  EXPECT_TRUE(AllFinite(t["body_quat"]));
  EXPECT_TRUE(t["wrist_force"].is_null());
  EXPECT_TRUE(j["caps"].is_null());
}

TEST(TrackFromClip, KeypointBodiesSitWhereTheClipsForwardKinematicsPutThem) {
  auto robot = LoadRobot("g1");
  const Clip clip = MakeSquatSwayClip(*robot, 2.0);
  const ViewerTrack t = TrackFromClip(*robot, clip, 10, 50);
  ASSERT_EQ(t.frames, 50);
  EXPECT_EQ(t.first_clip_frame, 10);
  const int nbody = robot->model()->nbody;
  for (int f : {0, 25, 49}) {
    for (int k = 0; k < robot->num_keypoints(); ++k) {
      const int b = robot->keypoint_body_ids()[k];
      for (int a = 0; a < 3; ++a) {
        EXPECT_NEAR(t.body_pos[3 * (f * nbody + b) + a], clip.body_pos[3 * ((10 + f) * clip.num_bodies() + k) + a],
                    1e-9)
            << "frame " << f << " keypoint " << k;
      }
    }
  }
}

TEST(TrackFromClip, RejectsARangeOutsideTheClipAndAnotherRobotsClip) {
  auto g1 = LoadRobot("g1");
  auto l7 = LoadRobot("l7");
  const Clip clip = MakeStandingClip(*g1, 1.0);
  EXPECT_NE(ErrorOf([&] { TrackFromClip(*g1, clip, 40, 20); }).find("frames [40, 60)"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { TrackFromClip(*l7, clip); }).find("not robot l7's"), std::string::npos);
  std::vector<double> pos = {0, 0, std::nan("")}, quat = {1, 0, 0, 0}, joints(g1->num_joints(), 0.0);
  EXPECT_NE(ErrorOf([&] { TrackFromQpos(*g1, "x", pos, quat, joints); }).find("not finite"), std::string::npos);
}

TEST(BuildViewerScene, ALibraryClipOrAnNpzGivesTheReferenceTrack) {
  auto robot = LoadRobot("g1");
  TempDir dir;
  const Clip clip = MakeSquatSwayClip(*robot, 2.0);
  ViewOptions o;
  o.source = WriteLibrary(dir, *robot, clip);
  o.clip = clip.name;
  ViewerScene s = BuildViewerScene(o, ByName);
  ASSERT_EQ(s.tracks.size(), 1u);
  EXPECT_EQ(s.tracks[0].frames, clip.num_frames);
  EXPECT_EQ(s.motion, clip.name);

  o.clip = "nope";
  EXPECT_NE(ErrorOf([&] { BuildViewerScene(o, ByName); }).find("--clip 'nope': no such clip; the library has " +
                                                                clip.name),
            std::string::npos);

  o.source = dir.File(clip.name + ".npz");
  WriteNpz(o.source, clip, robot->spec().root_body());
  o.clip.clear();
  s = BuildViewerScene(o, ByName);
  EXPECT_EQ(s.tracks[0].frames, clip.num_frames);

  std::filesystem::create_directories(dir.File("run"));
  std::ofstream(dir.File("run/eval.csv")) << "x\n";
  o.source = dir.File("run");
  EXPECT_NE(ErrorOf([&] { BuildViewerScene(o, ByName); }).find("without recorded rollouts: run `heft eval ... --record`"),
            std::string::npos);

  o.source = dir.File("missing.txt");
  EXPECT_NE(ErrorOf([&] { BuildViewerScene(o, ByName); }).find("expected a motion library directory"),
            std::string::npos);
}

TEST(BuildViewerScene, ARecordedEvalRunGivesReferenceAndRolloutWithWristForcesAndCaps) {
  auto robot = LoadRobot("g1");
  TempDir dir;
  const Clip clip = MakeSquatSwayClip(*robot, 2.0);
  const std::string lib = WriteLibrary(dir, *robot, clip);
  auto motions = MotionLibrary::Open(lib)->LoadSet();
  // Zero actions: the robot falls (terminates early) under 20 kg.
  RolloutOptions ro;
  ro.payload_kg = 20.0;
  ro.segment_s = 1.0;
  auto zero = [](const VectorEnv& env, float* a) {
    std::fill(a, a + static_cast<size_t>(env.num_envs()) * env.num_joints(), 0.0f);
  };
  const auto rollouts = RunRollouts(testing::QuietConfig(*robot), robot, motions, zero, ro);
  ASSERT_EQ(rollouts.size(), 2u);
  ASSERT_EQ(rollouts[1].start_frame, 50);
  const std::string run = dir.File("run");
  WriteRecording(run, {"g1", lib, "lib"}, rollouts);

  // The CSV reads back as it was recorded.
  const auto back = ParseRecordedRollouts(RecordedRolloutsCsv(rollouts), "csv");
  ASSERT_EQ(back.size(), 2u);
  EXPECT_EQ(back[1].start_frame, 50);
  EXPECT_EQ(back[1].horizon, rollouts[1].horizon);
  EXPECT_EQ(back[1].completed, rollouts[1].completed);
  ASSERT_EQ(back[1].joint_pos.size(), rollouts[1].joint_pos.size());
  EXPECT_NEAR(back[1].joint_pos.back(), rollouts[1].joint_pos.back(), 1e-6);

  config::PayloadCapsFile caps = MakeCapsFileHeader(SearchSettings(), "g1", "expert.ckpt");
  auto* mc = caps.add_motions();
  mc->set_motion(clip.name);
  mc->add_cap_kg(25.0);
  WriteCapsFile(dir.File("caps.pb"), caps);

  ViewOptions o;
  o.source = run;
  o.rollout = 1;
  o.caps = dir.File("caps.pb");
  const ViewerScene s = BuildViewerScene(o, ByName);
  ASSERT_EQ(s.tracks.size(), 2u);
  EXPECT_EQ(s.tracks[0].first_clip_frame, 50);
  EXPECT_EQ(s.tracks[0].frames, rollouts[1].horizon + 1);
  EXPECT_EQ(s.tracks[1].frames, rollouts[1].evaluated_frames() + 1);
  EXPECT_EQ(s.tracks[1].load_kg, 20.0);
  ASSERT_EQ(s.tracks[1].wrist_force.size(), 6u * s.tracks[1].frames);
  // The load (ramped in after the reset) pulls each wrist straight down
  // with at most 10 kg.
  const double* last = &s.tracks[1].wrist_force[6 * (s.tracks[1].frames - 1)];
  for (int side = 0; side < 2; ++side) {
    EXPECT_NEAR(last[3 * side], 0.0, 1e-9);
    EXPECT_NEAR(last[3 * side + 1], 0.0, 1e-9);
    EXPECT_LT(last[3 * side + 2], -5.0 * 9.81);
    EXPECT_GE(last[3 * side + 2], -10.0 * 9.81 - 1e-6);
  }
  ASSERT_TRUE(s.caps.present);
  EXPECT_EQ(s.caps.cap_kg, std::vector<double>{25.0});
  const json j = json::parse(SceneJson(s));
  EXPECT_EQ(j["caps"]["cap_kg"][0].get<double>(), 25.0);
  EXPECT_EQ(j["tracks"][1]["wrist_force"].size(), 6u * s.tracks[1].frames);

  o.rollout = 7;
  EXPECT_NE(ErrorOf([&] { BuildViewerScene(o, ByName); }).find("--rollout 7: expected 0..1"), std::string::npos);
  o.rollout = -1;
  o.clip = "walk";
  EXPECT_NE(ErrorOf([&] { BuildViewerScene(o, ByName); }).find("--clip 'walk': no rollout of that motion"),
            std::string::npos);
  o.clip.clear();
  caps.set_robot("l7");
  WriteCapsFile(dir.File("caps_l7.pb"), caps);
  o.caps = dir.File("caps_l7.pb");
  EXPECT_NE(ErrorOf([&] { BuildViewerScene(o, ByName); }).find("robot 'l7': expected 'g1'"), std::string::npos);
}

// GET `path` from 127.0.0.1:port; returns the whole response.
std::string Get(int port, const std::string& path) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    ::close(fd);
    return "";
  }
  const std::string req = "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  (void)!::send(fd, req.data(), req.size(), 0);
  std::string out;
  char buf[4096];
  ssize_t n;
  while ((n = ::recv(fd, buf, sizeof(buf), 0)) > 0) out.append(buf, static_cast<size_t>(n));
  ::close(fd);
  return out;
}

TEST(LocalHttpServer, ServesOnLoopbackOnlyAndAnswersUnknownPathsWith404) {
  LocalHttpServer server(0, [](const std::string& path, const std::string& query) -> HttpResponse {
    if (path == "/hello") return {200, "text/plain", "hi " + query};
    return {404, "text/plain", "no"};
  });
  ASSERT_GT(server.port(), 0);
  // An idle connection (as browsers preconnect) does not block others.
  const int idle = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(server.port()));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(::connect(idle, reinterpret_cast<sockaddr*>(&a), sizeof(a)), 0);
  const std::string ok = Get(server.port(), "/hello?x=1");
  EXPECT_EQ(ok.rfind("HTTP/1.1 200 OK\r\n", 0), 0u) << ok;
  EXPECT_NE(ok.find("\r\n\r\nhi x=1"), std::string::npos);
  EXPECT_EQ(Get(server.port(), "/other").rfind("HTTP/1.1 404", 0), 0u);
  ::close(idle);
  EXPECT_GE(server.requests(), 2);
  // The listening socket is bound to 127.0.0.1 itself.
  EXPECT_NE(ErrorOf([&] { LocalHttpServer taken(server.port(), nullptr); }).find("127.0.0.1:"), std::string::npos);
}

}  // namespace
}  // namespace heft
