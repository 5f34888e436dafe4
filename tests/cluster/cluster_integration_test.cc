// The distributed actor-learner as real processes (param_server, learner,
// rollout_worker binaries from build/bin) over real Cyclone DDS, pinned to
// loopback. Each test uses its own DDS domain. Bounded in time: every wait
// has a limit, and LocalCluster kills what is left.
#include <signal.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "heft/cluster/local_cluster.h"
#include "heft/cluster/process.h"
#include "heft/cluster/param_client.h"
#include "heft/cluster/trajectory_chunk.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/rl/checkpoint.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/observation_layout.h"
#include "heft/transport/dds_bus.h"
#include "heft/tensorboard.pb.h"
#include "heft/transport/topics.h"
#include "tests/cluster/cluster_test_util.h"
#include "tests/cluster/status_watcher.h"
#include "tests/testing/test_paths.h"

namespace heft::cluster {
namespace {

namespace fs = std::filesystem;
using testing::StatusWatcher;
using testing::TempDir;

class ClusterIntegration : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    // Loopback only, for this process and the services it starts.
    ::setenv("CYCLONEDDS_URI", ("file://" + SourcePath("configs/dds/loopback.xml")).c_str(), 1);
  }
  // Writes the cluster config and returns its path.
  std::string WriteConfig(int domain, int max_iterations, int workers = 2) {
    const auto proto = testing::TinyClusterProto(dir_.File("run"), max_iterations, domain, workers);
    const std::string path = dir_.File("cluster.textproto");
    WriteFileAtomically(path, TextProtoString(proto));
    return path;
  }
  static LocalClusterOptions Options(const std::string& path) {
    LocalClusterOptions o;
    o.config_path = path;
    return o;
  }
  static int64_t Iteration(StatusWatcher& w) { return w.Get("learner").iteration(); }

  TempDir dir_;
};

// Valid-looking chunks built for another config, and a truncated one.
std::vector<std::string> BadChunks(const LoadedClusterConfig& config) {
  const auto& ec = config.train.env_config();
  auto robot = RobotModel::Load(ec.robot());
  const auto layouts = BuildObsLayouts(ec, robot->num_joints(), robot->num_keypoints());
  ChunkBuilder b(MakeChunkSchema(ec, *robot, layouts, config.train.ppo().rollout_length(), config.worker_envs));
  b.chunk().set_worker_id("intruder");
  b.chunk().set_policy_version(1);
  const std::string good = b.chunk().SerializeAsString();
  auto wrong_layout = b.chunk();
  wrong_layout.set_layout_fingerprint("0badf00d");
  auto l7 = b.chunk();
  {
    auto l7_robot = RobotModel::Load(SourcePath("configs/robots/l7.textproto"));
    config::EnvConfig l7_env = ec;
    l7_env.set_robot(SourcePath("configs/robots/l7.textproto"));
    l7.set_robot(l7_robot->name());
    l7.set_config_fingerprint(ConfigFingerprint(l7_env, *l7_robot));
  }
  auto other_config = b.chunk();
  other_config.set_config_fingerprint("12345678");
  return {good.substr(0, good.size() / 3), wrong_layout.SerializeAsString(), l7.SerializeAsString(),
          other_config.SerializeAsString()};
}

TEST_F(ClusterIntegration, TrainsOnLoopbackAccountsForEveryChunkAndRejectsBadOnes) {
  const int domain = 71;
  const std::string path = WriteConfig(domain, 1000);
  auto bus = transport::MakeDdsBus(domain);
  StatusWatcher watch(*bus);
  LocalCluster cluster(Options(path));
  cluster.StartAll();
  ASSERT_TRUE(watch.WaitFor([](StatusWatcher& w) { return Iteration(w) >= 3; }, 180))
      << "learner log: " << cluster.learner().log_path();

  // Bad input: rejected, logged, counted; the learner keeps training.
  const auto bad = BadChunks(LoadClusterConfig(path));
  {
    auto data_bus = transport::MakeDdsBus(domain + 1);
    auto writer = data_bus->CreateWriter(transport::kTrajectoryTopic, transport::TrajectoryQos());
    ASSERT_TRUE(watch.WaitFor([&](StatusWatcher&) { return writer->matched_readers() > 0; }, 10));
    for (const auto& b : bad) ASSERT_TRUE(writer->Write("intruder", b));
    const int64_t at = Iteration(watch);
    ASSERT_TRUE(watch.WaitFor([&](StatusWatcher& w) {
      return w.Get("learner").chunks_rejected() == static_cast<int64_t>(bad.size()) && Iteration(w) >= at + 2;
    }, 120)) << watch.Get("learner").DebugString();
  }
  const auto learner_beat = watch.Get("learner");
  EXPECT_NE(learner_beat.message().find("layout_fingerprint"), std::string::npos) << learner_beat.message();
  EXPECT_NE(learner_beat.message().find("config_fingerprint"), std::string::npos) << learner_beat.message();
  EXPECT_NE(learner_beat.message().find("payload"), std::string::npos) << learner_beat.message();
  EXPECT_NE(learner_beat.message().find("robot"), std::string::npos) << learner_beat.message();
  {
    std::ifstream log(cluster.learner().log_path());
    const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find("rejected chunk from intruder"), std::string::npos);
  }

  // Workers stop (gracefully: the chunk in flight is delivered, the last
  // heartbeat carries the totals); then every chunk sent is accounted for.
  for (int k = 0; k < 2; ++k) cluster.worker(k).Signal(SIGTERM);
  for (int k = 0; k < 2; ++k) {
    ASSERT_TRUE(cluster.worker(k).Wait(30));
    EXPECT_EQ(cluster.worker(k).exit_code(), 0) << cluster.worker(k).log_path();
  }
  std::this_thread::sleep_for(std::chrono::seconds(2));
  ASSERT_TRUE(watch.WaitFor([&](StatusWatcher& w) {
    const auto l = w.Get("learner");
    int64_t sent = 0;
    for (int k = 0; k < 2; ++k) sent += w.Get("worker-" + std::to_string(k)).chunks();
    return l.chunks() == sent + static_cast<int64_t>(bad.size());
  }, 10)) << watch.Get("learner").DebugString();
  const auto l = watch.Get("learner");
  int64_t sent_frames = 0;
  for (int k = 0; k < 2; ++k) {
    const auto w = watch.Get("worker-" + std::to_string(k));
    EXPECT_EQ(w.state(), "stopped");
    EXPECT_GT(w.chunks(), 0);
    sent_frames += w.frames();
    bool found = false;
    for (const auto& wc : l.worker_chunks()) {
      if (wc.worker_id() == w.id() && wc.incarnation() == w.incarnation()) {
        found = true;
        EXPECT_EQ(wc.chunks(), w.chunks()) << w.id();
        EXPECT_EQ(wc.frames(), w.frames()) << w.id();
      }
    }
    EXPECT_TRUE(found) << w.id();
  }
  // Received = accepted + dropped for lag + rejected; frames match.
  EXPECT_EQ(l.chunks(), l.chunks_accepted() + l.chunks_dropped_lag() + l.chunks_rejected());
  EXPECT_EQ(l.frames_received(), sent_frames + static_cast<int64_t>(bad.size() - 1) * 8 * 4);  // the truncated one has no frames
  int64_t histogram = 0;
  for (auto v : l.lag_histogram()) histogram += v;
  EXPECT_EQ(histogram, l.chunks_accepted() + l.chunks_dropped_lag());
  // Every accepted chunk (8 steps x 4 envs) was trained on, two per update,
  // except an odd one waiting for its batch partner.
  EXPECT_EQ(l.frames(), (l.chunks_accepted() - l.chunks_accepted() % 2) * 32);
  EXPECT_EQ(l.chunks_missing(), 0);
  EXPECT_TRUE(std::isfinite(l.value_loss()));
  // The param_server stores what the learner published.
  ASSERT_TRUE(watch.WaitFor([&](StatusWatcher& w) { return w.Get("param_server").version() == l.version(); }, 10));
  EXPECT_EQ(l.version(), l.iteration() + 1);  // version 1 = the initial weights

  cluster.learner().Signal(SIGTERM);
  ASSERT_TRUE(cluster.learner().Wait(30));
  EXPECT_EQ(cluster.learner().exit_code(), 0);
  EXPECT_TRUE(fs::exists(dir_.File("run/learner_result.txt")));
  EXPECT_FALSE(fs::is_empty(dir_.File("run/tensorboard/teacher")));
  cluster.StopAll();
}

// The largest step of any event in the TensorBoard files under `dir` (their
// TFRecord framing walked; -1 if none parse), and the value of scalar `tag`
// at that step (NaN if it has none there).
std::pair<int64_t, double> LastTensorBoardStep(const std::string& dir, const std::string& tag) {
  int64_t last = -1;
  std::map<int64_t, double> tagged;
  for (const auto& e : fs::directory_iterator(dir)) {
    std::ifstream in(e.path(), std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    size_t pos = 0;
    while (pos + 12 <= bytes.size()) {
      uint64_t len = 0;
      for (int i = 0; i < 8; ++i) len |= static_cast<uint64_t>(static_cast<uint8_t>(bytes[pos + i])) << (8 * i);
      if (pos + 12 + len + 4 > bytes.size()) break;  // a record cut short: not written out
      tensorboard::Event event;
      if (event.ParseFromArray(bytes.data() + pos + 12, static_cast<int>(len))) {
        last = std::max(last, event.step());
        for (const auto& v : event.summary().value()) {
          if (v.tag() == tag) tagged[event.step()] = v.simple_value();
        }
      }
      pos += 12 + len + 4;
    }
  }
  return {last, tagged.count(last) ? tagged[last] : std::nan("")};
}

// The learner leaves without deleting its DDS entities (std::_Exit in
// services/learner/main.cc: Cyclone 0.10.2 can deadlock deleting its full
// trajectory reader while workers still write). Stopped three times while
// the workers stream, it must still leave its final checkpoint, its last
// heartbeat, its TensorBoard scalars and its result, all of the same last
// update, and the param_server must hold that version.
TEST_F(ClusterIntegration, ALearnerStoppedWhileWorkersStreamLosesNoCheckpointHeartbeatOrTensorBoardWrite) {
  const int domain = 78;
  const std::string path = WriteConfig(domain, 1000);
  auto bus = transport::MakeDdsBus(domain);
  StatusWatcher watch(*bus);
  LocalCluster cluster(Options(path));
  cluster.StartAll();
  int64_t resume_from = 0;
  for (int round = 0; round < 3; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    ASSERT_TRUE(watch.WaitFor([&](StatusWatcher& w) { return Iteration(w) >= resume_from + 2; }, 180))
        << "learner log: " << cluster.learner().log_path();
    const uint64_t incarnation = watch.Get("learner").incarnation();
    const std::string result_path = dir_.File("run/learner_result.txt");
    fs::remove(result_path);
    cluster.learner().Signal(SIGTERM);  // the workers keep writing
    ASSERT_TRUE(cluster.learner().Wait(60)) << "the learner did not exit: " << cluster.learner().log_path();
    EXPECT_EQ(cluster.learner().exit_code(), 0);

    auto result = testing::ReadResult(result_path);
    ASSERT_TRUE(result.count("version") && result.count("iterations") && result.count("frames")) << result_path;
    const int64_t version = std::stoll(result["version"]), iterations = std::stoll(result["iterations"]),
                  frames = std::stoll(result["frames"]);
    // The last heartbeat of that incarnation: stopped, at the result's version.
    EXPECT_TRUE(watch.WaitFor([&](StatusWatcher& w) {
      const auto l = w.Get("learner");
      return l.incarnation() == incarnation && l.state() == "stopped" && l.version() == version;
    }, 20)) << "last learner beat: " << watch.Get("learner").DebugString();
    // The local checkpoint of the last update, whole.
    const std::string ckpt = CheckpointPath(dir_.File("run/checkpoints"), config::TrainConfig::TEACHER, iterations);
    ASSERT_TRUE(fs::exists(ckpt)) << ckpt;
    const Checkpoint c = ReadCheckpoint(ckpt);
    EXPECT_EQ(c.manifest.version(), version);
    EXPECT_EQ(c.manifest.frames(), frames);
    // TensorBoard has the last update's scalars (step = frames), its version among them.
    const auto [step, tb_version] = LastTensorBoardStep(dir_.File("run/tensorboard/teacher"), "cluster/version");
    EXPECT_EQ(step, frames);
    EXPECT_EQ(tb_version, static_cast<double>(version));
    // The param_server stores it.
    EXPECT_TRUE(watch.WaitFor([&](StatusWatcher& w) { return w.Get("param_server").version() == version; }, 20));

    resume_from = iterations;
    cluster.StartLearner();
  }
  cluster.StopAll();
}

TEST_F(ClusterIntegration, SurvivesKilledWorkerLearnerAndParamServer) {
  const int domain = 74;
  const std::string path = WriteConfig(domain, 1000);
  auto bus = transport::MakeDdsBus(domain);
  StatusWatcher watch(*bus);
  LocalCluster cluster(Options(path));
  cluster.StartAll();
  ASSERT_TRUE(watch.WaitFor([](StatusWatcher& w) { return Iteration(w) >= 2; }, 180));

  // 1. kill -9 a worker: the learner trains on with the other one.
  const uint64_t old_worker = watch.Get("worker-0").incarnation();
  cluster.worker(0).Signal(SIGKILL);
  ASSERT_TRUE(cluster.worker(0).Wait(10));
  const int64_t at_kill = Iteration(watch);
  // Not just alive: the survivor fills the batches (credits follow the live
  // workers), at a rate like before. Tiny config: ~0.5 s per update.
  ASSERT_TRUE(watch.WaitFor([&](StatusWatcher& w) { return Iteration(w) >= at_kill + 10; }, 60))
      << "iterations since the kill: " << Iteration(watch) - at_kill;
  // ... and a restarted worker rejoins (a new incarnation sends chunks).
  cluster.StartWorker(0);
  ASSERT_TRUE(watch.WaitFor([&](StatusWatcher& w) {
    const auto worker = w.Get("worker-0");
    if (worker.incarnation() == old_worker) return false;
    const auto learner = w.Get("learner");
    for (const auto& wc : learner.worker_chunks()) {
      if (wc.worker_id() == "worker-0" && wc.incarnation() == worker.incarnation() && wc.chunks() > 0) return true;
    }
    return false;
  }, 120));

  // 2. kill -9 the learner: the restarted one resumes from the stored
  // latest version and never publishes a lower one.
  const uint64_t old_learner = watch.Get("learner").incarnation();
  cluster.learner().Signal(SIGKILL);
  ASSERT_TRUE(cluster.learner().Wait(10));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const int64_t stored = watch.Get("param_server").version();
  const int64_t stored_iteration = Iteration(watch);
  ASSERT_GE(stored, 3);
  cluster.StartLearner();
  ASSERT_TRUE(watch.WaitFor([&](StatusWatcher& w) {
    const auto l = w.Get("learner");
    return l.incarnation() != old_learner && l.iteration() >= stored_iteration + 2;
  }, 180));
  for (const auto& h : watch.History("learner")) {
    if (h.incarnation() == old_learner || h.version() == 0) continue;  // 0: before it resumed
    EXPECT_GE(h.version(), stored) << "version regression after the learner restart";
  }
  EXPECT_GT(watch.Get("param_server").version(), stored);

  // 3. kill -9 the param_server in the middle of writing a version: no
  // corrupted checkpoint is ever served afterwards.
  const std::string store = dir_.File("run/params");
  cluster.param_server().Signal(SIGKILL);
  ASSERT_TRUE(cluster.param_server().Wait(10));
  cluster.StartParamServer({"HEFT_FAULT_PARAM_WRITE_PAUSE_S=30"});  // pauses halfway through each write
  bool mid_write = false;
  for (int i = 0; i < 600 && !mid_write; ++i) {
    for (const auto& e : fs::directory_iterator(store)) mid_write |= e.path().extension() == ".tmp";
    if (!mid_write) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ASSERT_TRUE(mid_write) << "the param_server never started a write";
  cluster.param_server().Signal(SIGKILL);
  ASSERT_TRUE(cluster.param_server().Wait(10));
  // The half-written files the kill left (the restarted server removes
  // them; its own writes make .tmp files too, briefly, so only these count).
  std::vector<fs::path> interrupted;
  for (const auto& e : fs::directory_iterator(store)) {
    if (e.path().extension() == ".tmp") interrupted.push_back(e.path());
  }
  ASSERT_FALSE(interrupted.empty());
  // The interrupted version is usually the one the learner uploads again,
  // whose write would replace its .tmp anyway; a leftover of version 0,
  // which no upload writes again, is gone only if startup removes it.
  interrupted.push_back(fs::path(store) / "v0000000000.ckpt.tmp");
  std::ofstream(interrupted.back().string()) << "half a checkpoint";
  cluster.StartParamServer();
  const int64_t before = watch.Get("learner").version();
  ASSERT_TRUE(watch.WaitFor([&](StatusWatcher& w) { return w.Get("param_server").version() > before; }, 120));
  for (const auto& tmp : interrupted) EXPECT_FALSE(fs::exists(tmp)) << tmp << " outlived the restart";
  // Every version it announces can be fetched and verifies. (The learner is
  // paused so the server does not prune versions while we fetch them.)
  cluster.learner().Signal(SIGSTOP);
  std::this_thread::sleep_for(std::chrono::seconds(1));
  ParamClient client(*bus, "integration-test");
  const auto ann = client.Latest(10);
  ASSERT_TRUE(ann);
  ASSERT_GT(ann->stored_versions_size(), 0);
  for (int64_t v : ann->stored_versions()) {
    const auto blob = client.Fetch(v, 20);
    ASSERT_TRUE(blob) << "version " << v << ": " << client.last_error();
    EXPECT_NO_THROW(VerifyCheckpointBytes(*blob, "fetched"));
    EXPECT_EQ(ParseCheckpoint(*blob, "fetched").manifest.version(), v);
  }
  cluster.learner().Signal(SIGCONT);
  cluster.StopAll();
}

TEST(ClusterCli, StatusRunsFromTheSourceTreeWithTheRelativeDefaultConfig) {
  // The default config path is relative to the source tree; it names its
  // DDS config relative to itself (loopback).
  const std::string cmd = "cd '" + SourceDir() + "' && '" + ServiceBinary("heft") +
                          "' cluster status --wait 0.3 > /dev/null 2>&1";
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
}

}  // namespace
}  // namespace heft::cluster
