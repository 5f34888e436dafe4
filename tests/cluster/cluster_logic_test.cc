// The distributed actor-learner's logic in one process over the in-memory
// bus (the DDS integration tests run the real services): chunk validation,
// policy-lag accounting, bad-chunk rejection, and the full param_server ->
// worker -> learner -> param_server loop.
#include <atomic>
#include <chrono>
#include <cmath>
#include <functional>
#include <random>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "heft/cluster/cluster_status.h"
#include "heft/cluster/hub_watch.h"
#include "heft/cluster/learner_service.h"
#include "heft/cluster/param_client.h"
#include "heft/cluster/param_server.h"
#include "heft/cluster/rollout_worker.h"
#include "heft/cluster/trajectory_chunk.h"
#include "heft/rl/checkpoint.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/observation_layout.h"
#include "heft/transport/memory_bus.h"
#include "heft/transport/topics.h"
#include "tests/cluster/cluster_test_util.h"
#include "tests/testing/test_paths.h"

namespace heft::cluster {
namespace {

using testing::TempDir;

ChunkSchema SchemaOf(const LoadedClusterConfig& c) {
  const auto& ec = c.train.env_config();
  auto robot = RobotModel::Load(ec.robot());
  return MakeChunkSchema(ec, *robot, BuildObsLayouts(ec, robot->num_joints(), robot->num_keypoints()),
                         c.train.ppo().rollout_length(), c.worker_envs);
}

// A well-formed chunk of zeros (plus one time-out) acted with `version`.
TrajectoryChunk ZeroChunk(const ChunkSchema& s, int64_t version, uint64_t sequence = 0) {
  ChunkBuilder b(s);
  const auto& d = s.dims;
  std::vector<float> teacher(s.envs * d.teacher_obs), student(s.envs * d.student_obs),
      privileged(s.envs * d.privileged_obs), critic(s.envs * d.critic_obs, 0.5f), actions(s.envs * d.actions),
      lp(s.envs, -1.0f), r(s.envs, 1.0f);
  std::vector<uint8_t> term(s.envs), trunc(s.envs);
  for (int t = 0; t < s.steps; ++t) {
    b.RecordInputs(t, ObsBatch{teacher.data(), student.data(), privileged.data(), critic.data()}, actions.data(),
                   lp.data());
    trunc[0] = t == 3;
    b.RecordResults(t, r.data(), term.data(), trunc.data(), critic.data());
  }
  b.RecordLast(critic.data());
  auto c = b.chunk();
  c.set_worker_id("hand");
  c.set_student_acted(false);  // a teacher-phase worker's
  c.set_incarnation(7);
  c.set_sequence(sequence);
  c.set_policy_version(version);
  return c;
}


// HubWatch on a synthetic clock: each hub's time without a match counts
// from the first check that finds it unmatched; a match resets it; 0 is off.
TEST(HubWatch, ThrowsOnceAHubStaysUnmatchedForTheLimitAndNamesIt) {
  using Clock = cluster::HubWatch::Clock;
  const auto t0 = Clock::now();
  auto at = [&](double s) { return t0 + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s)); };
  cluster::HubWatch watch("worker-7", 10.0, "worker.hub_lost_exit_s");
  watch.Check("learner", 0, at(5));   // unmatched since 5 s
  watch.Check("learner", 1, at(8));   // matched: the count starts again
  watch.Check("learner", 0, at(9));   // unmatched since 9 s
  watch.Check("learner", 0, at(18));  // 9 s
  watch.Check("param_server", 1, at(18));
  try {
    watch.Check("learner", 0, at(19.2));
    ADD_FAILURE() << "no HubLost after 10.2 s without a learner";
  } catch (const cluster::HubLost& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("worker-7: no learner matched for 10 s (worker.hub_lost_exit_s): exiting"), std::string::npos)
        << msg;
  }
  // Sparse checks: one unmatched check after a long matched gap starts the
  // count; it does not end it.
  cluster::HubWatch sparse("w", 3.0, "opt");
  sparse.Check("coordinator", 1, at(0));
  EXPECT_NO_THROW(sparse.Check("coordinator", 0, at(30)));
  EXPECT_NO_THROW(sparse.Check("coordinator", 0, at(32)));
  EXPECT_THROW(sparse.Check("coordinator", 0, at(33.5)), cluster::HubLost);
  // A hub never matched counts from its first check.
  cluster::HubWatch fresh("w", 3.0, "opt");
  EXPECT_NO_THROW(fresh.Check("coordinator", 0, at(100)));
  EXPECT_THROW(fresh.Check("coordinator", 0, at(104)), cluster::HubLost);
  cluster::HubWatch off("w", 0.0, "opt");
  EXPECT_NO_THROW(off.Check("coordinator", 0, at(0)));
  EXPECT_NO_THROW(off.Check("coordinator", 0, at(3600)));
}

TEST(HubWatch, ANegativeOrNanLimitInTheClusterConfigIsAnErrorNamingTheField) {
  for (const double bad : {-1.0, std::nan("")}) {
    auto proto = testing::TinyClusterProto("/tmp/heft_hub_watch_config", 1, 0);
    proto.mutable_worker()->set_hub_lost_exit_s(bad);
    config::TrainConfig train = LoadTrainConfig(proto.train());
    FinishTrainConfig(&train, "tiny");
    try {
      FinishClusterConfig(proto, train, "c.textproto");
      ADD_FAILURE() << "accepted worker.hub_lost_exit_s " << bad;
    } catch (const Error& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find("c.textproto: field worker.hub_lost_exit_s: value "), std::string::npos) << msg;
      EXPECT_NE(msg.find("expected >= 0 (0: never exit)"), std::string::npos) << msg;
    }
  }
}

TEST(TrajectoryChunk, AWellFormedChunkValidates) {
  TempDir dir;
  const auto config = testing::TinyCluster(dir.path(), 1);
  const auto schema = SchemaOf(config);
  const auto chunk = ZeroChunk(schema, 1);
  RolloutSegment seg;
  ChunkArrays arrays;
  EXPECT_EQ(ValidateChunk(chunk, schema, &seg, &arrays), "");
  EXPECT_EQ(seg.steps, 8);
  EXPECT_EQ(seg.envs, 4);
  EXPECT_EQ(seg.num_final, 1);
  EXPECT_EQ(seg.final_index[0], 3 * 4 + 0);
  // The wire form round-trips.
  TrajectoryChunk back;
  ASSERT_TRUE(back.ParseFromString(chunk.SerializeAsString()));
  EXPECT_EQ(ValidateChunk(back, schema, &seg, &arrays), "");
}

TEST(TrajectoryChunk, TheWireFormRebuildsCriticRowsAndCarriesStudentStatistics) {
  TempDir dir;
  const auto config = testing::TinyCluster(dir.path(), 1);
  const auto schema = SchemaOf(config);
  const auto& d = schema.dims;
  ASSERT_GT(schema.critic_extra_dim(), 0);
  std::mt19937 rng(1);
  std::uniform_real_distribution<float> u(-2, 2);
  auto random = [&](size_t n) {
    std::vector<float> v(n);
    for (auto& x : v) x = u(rng);
    return v;
  };
  const size_t n = schema.envs;
  std::vector<std::vector<float>> critic_rows, student_rows;
  ChunkBuilder b(schema);
  b.Begin(/*student_stats_only=*/true);
  std::vector<float> a(n * d.actions), lp(n), r(n);
  std::vector<uint8_t> flags(n);
  for (int t = 0; t < schema.steps; ++t) {
    auto teacher = random(n * d.teacher_obs), privileged = random(n * d.privileged_obs), student = random(n * d.student_obs),
         extras = random(n * schema.critic_extra_dim());
    // A critic row as the env writes it: teacher, privileged, extras.
    std::vector<float> critic;
    for (size_t i = 0; i < n; ++i) {
      critic.insert(critic.end(), teacher.begin() + i * d.teacher_obs, teacher.begin() + (i + 1) * d.teacher_obs);
      critic.insert(critic.end(), privileged.begin() + i * d.privileged_obs,
                    privileged.begin() + (i + 1) * d.privileged_obs);
      critic.insert(critic.end(), extras.begin() + i * schema.critic_extra_dim(),
                    extras.begin() + (i + 1) * schema.critic_extra_dim());
    }
    critic_rows.push_back(critic);
    student_rows.push_back(student);
    b.RecordInputs(t, ObsBatch{teacher.data(), student.data(), privileged.data(), critic.data()}, a.data(),
                   lp.data());
    b.RecordResults(t, r.data(), flags.data(), flags.data(), critic.data());
  }
  b.RecordLast(critic_rows.back().data());
  const auto chunk = b.chunk();
  EXPECT_TRUE(chunk.student_obs().empty());
  EXPECT_LT(chunk.critic_obs().size(), n * schema.steps * d.critic_obs * sizeof(float) / 4);
  RolloutSegment seg;
  ChunkArrays arrays;
  ASSERT_EQ(ValidateChunk(chunk, schema, &seg, &arrays), "");
  for (int t = 0; t < schema.steps; ++t) {
    for (size_t k = 0; k < n * d.critic_obs; ++k) {
      ASSERT_EQ(seg.critic[t * n * d.critic_obs + k], critic_rows[t][k]) << t << " " << k;
    }
  }
  EXPECT_EQ(seg.student, nullptr);
  ASSERT_NE(seg.student_sum, nullptr);
  for (int j = 0; j < d.student_obs; j += 97) {
    double sum = 0, sum_sq = 0;
    for (const auto& rows : student_rows) {
      for (size_t i = 0; i < n; ++i) {
        sum += rows[i * d.student_obs + j];
        sum_sq += static_cast<double>(rows[i * d.student_obs + j]) * rows[i * d.student_obs + j];
      }
    }
    EXPECT_NEAR(seg.student_sum[j], sum, 1e-9) << j;
    EXPECT_NEAR(seg.student_sum_sq[j], sum_sq, 1e-9) << j;
  }
}

TEST(TrajectoryChunk, EachDefectIsNamed) {
  TempDir dir;
  const auto config = testing::TinyCluster(dir.path(), 1);
  const auto schema = SchemaOf(config);
  RolloutSegment seg;
  ChunkArrays arrays;
  auto with = [&](const std::function<void(TrajectoryChunk&)>& edit) -> std::string {
    auto c = ZeroChunk(schema, 1);
    edit(c);
    return ValidateChunk(c, schema, &seg, &arrays);
  };
  EXPECT_NE(with([](TrajectoryChunk& c) { c.mutable_teacher_obs()->resize(100); }).find("field teacher_obs"),
            std::string::npos);
  EXPECT_NE(with([](TrajectoryChunk& c) { c.set_layout_fingerprint("00000000"); }).find("field layout_fingerprint"),
            std::string::npos);
  EXPECT_NE(with([](TrajectoryChunk& c) { c.set_config_fingerprint("deadbeef"); }).find("unknown robot config"),
            std::string::npos);
  EXPECT_NE(with([](TrajectoryChunk& c) { c.set_robot("l7"); }).find("field robot"), std::string::npos);
  EXPECT_NE(with([](TrajectoryChunk& c) { c.set_critic_dim(c.critic_dim() + 1); }).find("field critic_dim"),
            std::string::npos);
  EXPECT_NE(with([](TrajectoryChunk& c) { c.set_final_index(0, 10000); }).find("field final_index[0]"),
            std::string::npos);
  EXPECT_NE(with([](TrajectoryChunk& c) {
              reinterpret_cast<float*>(c.mutable_rewards()->data())[5] = std::nanf("");
            }).find("field rewards: non-finite"),
            std::string::npos);
}

TEST(TrajectoryChunk, ConfigFingerprintIgnoresPerWorkerFieldsOnly) {
  TempDir dir;
  const auto config = testing::TinyCluster(dir.path(), 1);
  auto ec = config.train.env_config();
  auto robot = RobotModel::Load(ec.robot());
  const std::string base = ConfigFingerprint(ec, *robot);
  ec.set_num_envs(99);
  ec.set_seed(1234);
  ec.set_num_threads(3);
  EXPECT_EQ(ConfigFingerprint(ec, *robot), base);
  ec.mutable_payload()->set_global_cap_kg(ec.payload().global_cap_kg() + 1);
  EXPECT_NE(ConfigFingerprint(ec, *robot), base);
}

// Workers and the learner build their learners from the chunk schema's dims:
// the encoder's hidden inputs travel with them, and the config fingerprint
// tells a worker of another mask apart.
TEST(TrajectoryChunk, TheSchemaCarriesTheEncodersHiddenInputs) {
  TempDir dir;
  const auto config = testing::TinyCluster(dir.path(), 1);
  auto ec = config.train.env_config();
  auto robot = RobotModel::Load(ec.robot());
  const std::string base = ConfigFingerprint(ec, *robot);
  ec.mutable_observation()->add_encoder_hidden_blocks("root_lin_vel");
  const auto layouts = BuildObsLayouts(ec, robot->num_joints(), robot->num_keypoints());
  const int offset = layouts.privileged.Get("root_lin_vel").offset;
  EXPECT_EQ(MakeChunkSchema(ec, *robot, layouts, 8, 4).dims.encoder_hidden_inputs,
            (std::vector<int>{offset, offset + 1, offset + 2}));
  EXPECT_NE(ConfigFingerprint(ec, *robot), base);
}

// param_server and learner on threads, chunks sent by hand.
class LearnerOverMemoryBus : public ::testing::Test {
 protected:
  void SetUp() override {
    config_ = testing::TinyCluster(dir_.path(), 1000);
    config_.cluster.mutable_learner()->set_max_policy_lag(1);
    server_ = std::make_unique<ParamServer>(*bus_, config_.cluster.param_server(), dir_.File("params"), "ps");
    server_thread_ = std::thread([this] { server_->Run(stop_); });
    learner_ = std::make_unique<LearnerService>(*bus_, *bus_, config_, "learner");
    ASSERT_TRUE(learner_->Start(stop_));
    writer_ = bus_->CreateWriter(transport::kTrajectoryTopic, transport::TrajectoryQos());
    schema_ = SchemaOf(config_);
  }
  void TearDown() override {
    stop_ = true;
    server_thread_.join();
  }
  // Sends and lets the learner handle it.
  void Send(const std::string& payload) {
    ASSERT_TRUE(writer_->Write("hand", payload));
    ASSERT_TRUE(learner_->Poll(2.0));
  }

  TempDir dir_;
  std::shared_ptr<transport::Bus> bus_ = transport::MakeMemoryBus();
  std::atomic<bool> stop_{false};
  LoadedClusterConfig config_;
  std::unique_ptr<ParamServer> server_;
  std::thread server_thread_;
  std::unique_ptr<LearnerService> learner_;
  std::unique_ptr<transport::Writer> writer_;
  ChunkSchema schema_;
};

TEST_F(LearnerOverMemoryBus, VersionsAdvanceAndOldChunksAreDropped) {
  EXPECT_EQ(learner_->version(), 1);  // fresh start: version 1 published
  Send(ZeroChunk(schema_, 1, 0).SerializeAsString());
  EXPECT_EQ(learner_->version(), 1);  // half a batch
  Send(ZeroChunk(schema_, 1, 1).SerializeAsString());
  EXPECT_EQ(learner_->version(), 2);  // update -> version 2
  Send(ZeroChunk(schema_, 1, 2).SerializeAsString());  // lag 1: accepted
  Send(ZeroChunk(schema_, 2, 3).SerializeAsString());
  EXPECT_EQ(learner_->version(), 3);
  Send(ZeroChunk(schema_, 1, 4).SerializeAsString());  // lag 2 > 1: dropped
  const auto& c = learner_->counters();
  EXPECT_EQ(c.chunks_received, 5);
  EXPECT_EQ(c.chunks_accepted, 4);
  EXPECT_EQ(c.chunks_dropped_lag, 1);
  EXPECT_EQ(c.chunks_rejected, 0);
  EXPECT_EQ(c.lag_histogram[0], 3);
  EXPECT_EQ(c.lag_histogram[1], 1);
  EXPECT_EQ(c.lag_histogram[2], 1);
  EXPECT_EQ(c.iterations, 2);
  EXPECT_EQ(c.frames_trained, 2 * 2 * 8 * 4);
  // The param_server stores what the learner published.
  ParamClient client(*bus_, "test");
  for (int i = 0; i < 50 && (!client.Latest(0.1) || client.Latest(0.0)->version() < 3); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_TRUE(client.Latest(0.0));
  EXPECT_EQ(client.Latest(0.0)->version(), 3);
}

TEST_F(LearnerOverMemoryBus, BadChunksAreRejectedCountedAndTheLearnerKeepsServing) {
  const std::string good = ZeroChunk(schema_, 1).SerializeAsString();
  Send(good.substr(0, good.size() / 2));  // truncated
  auto wrong_layout = ZeroChunk(schema_, 1);
  wrong_layout.set_layout_fingerprint("0badf00d");
  Send(wrong_layout.SerializeAsString());
  // A chunk from a worker running the L7 config.
  {
    TempDir l7dir;
    auto l7 = testing::TinyClusterProto(l7dir.path(), 1, 0);
    l7.set_train(SourcePath("configs/train/l7_teacher.textproto"));
    config::TrainConfig train = LoadTrainConfig(l7.train());
    for (const auto& o : l7.train_overrides()) ApplyTextProtoOverride(o, &train);
    FinishTrainConfig(&train, "l7");
    const auto l7c = FinishClusterConfig(l7, train, "l7");
    auto chunk = ZeroChunk(SchemaOf(l7c), 1);
    Send(chunk.SerializeAsString());
  }
  auto future = ZeroChunk(schema_, 5, 7);  // a sequence of its own: rejected for its version
  Send(future.SerializeAsString());
  Send("not a chunk at all");
  const auto& c = learner_->counters();
  EXPECT_EQ(c.chunks_rejected, 5);
  EXPECT_EQ(c.chunks_accepted, 0);
  EXPECT_GE(c.rejected_by_reason.size(), 3u);
  // Still serving: two good chunks (sequences after the ones seen) make an update.
  Send(ZeroChunk(schema_, 1, 8).SerializeAsString());
  Send(ZeroChunk(schema_, 1, 9).SerializeAsString());
  EXPECT_EQ(learner_->version(), 2);
  EXPECT_EQ(c.chunks_accepted, 2);
}

// A chunk sent again (a replay of a worker's chunk, or a duplicate in
// flight) is trained on once: the second is rejected naming the sequence,
// and the worker's count is its chunks, not the copies.
TEST_F(LearnerOverMemoryBus, AReplayedChunkIsRejectedAsADuplicate) {
  const std::string first = ZeroChunk(schema_, 1, 0).SerializeAsString();
  Send(first);
  Send(first);
  const auto& c = learner_->counters();
  EXPECT_EQ(c.chunks_received, 2);
  EXPECT_EQ(c.chunks_accepted, 1);
  EXPECT_EQ(c.chunks_rejected, 1);
  EXPECT_EQ(c.rejected_by_reason.count("sequence"), 1u);
  Send(ZeroChunk(schema_, 1, 1).SerializeAsString());  // the next one: used, an update
  EXPECT_EQ(c.chunks_accepted, 2);
  EXPECT_EQ(learner_->version(), 2);
  Send(ZeroChunk(schema_, 1, 0).SerializeAsString());  // an older one again
  EXPECT_EQ(c.chunks_rejected, 2);
}

// A worker whose ppo.adapter_rollout differs from the learner's acts with
// the other actor: its chunks' log-probabilities are not the ones this
// learner's PPO ratio needs.
TEST_F(LearnerOverMemoryBus, AChunkActedByTheOtherActorIsRejectedNamingTheField) {
  auto student_acted = ZeroChunk(schema_, 1);
  student_acted.set_student_acted(true);  // this learner is a TEACHER-phase one
  Send(student_acted.SerializeAsString());
  const auto& c = learner_->counters();
  EXPECT_EQ(c.chunks_rejected, 1);
  EXPECT_EQ(c.chunks_accepted, 0);
  ASSERT_EQ(c.rejected_by_reason.size(), 1u);
  EXPECT_EQ(c.rejected_by_reason.begin()->first, "student_acted");
  auto unsaid = ZeroChunk(schema_, 1, 1);
  unsaid.clear_student_acted();  // a worker from before the field
  Send(unsaid.SerializeAsString());
  EXPECT_EQ(c.chunks_rejected, 2);
  EXPECT_EQ(c.rejected_by_reason.count("student_acted"), 1u);
  Send(ZeroChunk(schema_, 1, 2).SerializeAsString());  // teacher-acted: used
  EXPECT_EQ(c.chunks_accepted, 1);
}

TEST(ClusterOverMemoryBus, WorkersAndLearnerTrainAndEveryChunkIsAccountedFor) {
  TempDir dir;
  auto config = testing::TinyCluster(dir.path(), 3);
  auto bus = transport::MakeMemoryBus();
  std::atomic<bool> stop{false}, stop_workers{false};
  ParamServer server(*bus, config.cluster.param_server(), dir.File("params"), "ps");
  std::thread server_thread([&] { server.Run(stop); });
  LearnerService learner(*bus, *bus, config, "learner");
  std::vector<std::unique_ptr<RolloutWorker>> workers;
  for (int k = 0; k < 2; ++k) workers.push_back(std::make_unique<RolloutWorker>(*bus, *bus, config, "w" + std::to_string(k), k));
  std::vector<std::thread> worker_threads;
  for (auto& w : workers) worker_threads.emplace_back([&, wp = w.get()] { wp->Run(stop_workers); });
  ASSERT_TRUE(learner.Start(stop));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  auto in_time = [&] { return std::chrono::steady_clock::now() < deadline; };
  while (!learner.BudgetDone() && in_time()) learner.Poll(0.5);
  EXPECT_TRUE(learner.BudgetDone()) << "no progress in 120 s";
  stop_workers = true;
  // Drain: a worker blocked on a full queue finishes its write first.
  while (learner.Poll(0.5) && in_time()) {
  }
  for (auto& t : worker_threads) t.join();
  while (learner.Poll(0.3) && in_time()) {
  }
  const auto& c = learner.counters();
  EXPECT_GE(c.iterations, 3);
  EXPECT_GE(learner.version(), 4);
  int64_t sent = 0, sent_frames = 0;
  for (auto& w : workers) {
    EXPECT_GT(w->counters().chunks_sent, 0);
    EXPECT_GE(w->counters().version, 1);
    sent += w->counters().chunks_sent;
    sent_frames += w->counters().frames_sent;
    const std::string key = w->identity().id() + "/" + std::to_string(w->identity().incarnation());
    ASSERT_TRUE(c.per_worker.count(key)) << key;
    EXPECT_EQ(c.per_worker.at(key).chunks, w->counters().chunks_sent) << key;
    EXPECT_EQ(c.per_worker.at(key).missing(), 0) << key;
  }
  EXPECT_EQ(c.chunks_received, sent);
  EXPECT_EQ(c.frames_received, sent_frames);
  EXPECT_EQ(c.chunks_received, c.chunks_accepted + c.chunks_dropped_lag + c.chunks_rejected);
  EXPECT_EQ(c.chunks_rejected, 0);
  for (int i = 0; i < 100 && server.latest_version() < learner.version(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  stop = true;
  server_thread.join();
  EXPECT_EQ(server.latest_version(), learner.version());
}

TEST(ClusterOverMemoryBus, AdapterAndStudentPhasesStartFromTheStoredPreviousPhase) {
  // The same workers (stateless) through all three RMA phases; a new
  // learner per phase resumes from the param_server's latest version.
  TempDir dir;
  auto bus = transport::MakeMemoryBus();
  std::atomic<bool> stop{false}, stop_workers{false};
  const auto teacher = testing::TinyCluster(dir.path(), 2);
  ParamServer server(*bus, teacher.cluster.param_server(), dir.File("params"), "ps");
  std::thread server_thread([&] { server.Run(stop); });
  std::vector<std::unique_ptr<RolloutWorker>> workers;
  for (int k = 0; k < 2; ++k) workers.push_back(std::make_unique<RolloutWorker>(*bus, *bus, teacher, "w" + std::to_string(k), k));
  std::vector<std::thread> threads;
  for (auto& w : workers) threads.emplace_back([&, wp = w.get()] { wp->Run(stop_workers); });
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(240);
  int64_t last_version = 0;
  for (const auto phase : {config::TrainConfig::TEACHER, config::TrainConfig::ADAPTER, config::TrainConfig::STUDENT}) {
    auto config = teacher;
    config.train.set_phase(phase);
    LearnerService learner(*bus, *bus, config, "learner");
    ASSERT_TRUE(learner.Start(stop));
    // Versions carry on across phases: the first of this phase follows the last stored.
    EXPECT_EQ(learner.version(), last_version + 1) << config::TrainConfig::Phase_Name(phase);
    while (!learner.BudgetDone() && std::chrono::steady_clock::now() < deadline) learner.Poll(0.5);
    ASSERT_TRUE(learner.BudgetDone()) << config::TrainConfig::Phase_Name(phase) << ": no progress";
    EXPECT_EQ(learner.counters().chunks_rejected, 0) << config::TrainConfig::Phase_Name(phase);
    last_version = learner.version();
    for (int i = 0; i < 100 && server.latest_version() < last_version; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_EQ(server.latest_version(), last_version);
    auto blob = const_cast<ParamStore&>(server.store()).Get(last_version);
    ASSERT_TRUE(blob);
    EXPECT_EQ(ParseCheckpoint(*blob, "stored").manifest.phase(), phase);
  }
  stop_workers = true;
  for (auto& t : threads) t.join();
  stop = true;
  server_thread.join();
}

}  // namespace
}  // namespace heft::cluster

namespace heft::cluster {
namespace {

TEST(ClusterStatusTable, TheLearnersRowListsTheWorkersItHearsFrom) {
  Heartbeat learner;
  learner.set_id("learner");
  learner.set_role(Heartbeat::LEARNER);
  learner.set_version(7);
  learner.set_wall_time(100.0);
  for (const auto& [id, inc, acc] : {std::tuple<const char*, int, int>{"worker-b", 1, 3}, {"worker-a", 1, 2},
                                     {"worker-b", 2, 4}}) {
    auto* w = learner.add_worker_chunks();
    w->set_worker_id(id);
    w->set_incarnation(inc);
    w->set_accepted(acc);
  }
  const std::string table = FormatStatusTable({learner}, 101.0);
  EXPECT_NE(table.find("workers 2: worker-a=2 worker-b=7\n"), std::string::npos) << table;
  Heartbeat alone = learner;
  alone.clear_worker_chunks();
  EXPECT_EQ(FormatStatusTable({alone}, 101.0).find("workers "), std::string::npos);
}

}  // namespace
}  // namespace heft::cluster
