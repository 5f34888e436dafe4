// The labeler farm as processes (build/bin/labeler coordinator | worker |
// submit | status | results) over real Cyclone DDS on loopback and a real
// SQLite store: correctness against the in-process Algorithm 1, kill -9 of
// a worker mid-task, a coordinator restart mid-job, two workers racing on
// one expired lease, and bad submissions. Every wait is bounded.
#include <signal.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "heft/cluster/process.h"
#include "heft/common/paths.h"
#include "heft/labeler/farm_worker.h"
#include "heft/labeler/job_store.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/procedural.h"
#include "heft/rl/checkpoint.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/env_config.h"
#include "heft/wpc/caps_file.h"
#include "heft/wpc/expert.h"
#include "heft/wpc/window_search.h"
#include "tests/testing/test_paths.h"

namespace heft::labeler {
namespace {

namespace fs = std::filesystem;
using cluster::ChildProcess;
using testing::TempDir;

struct CliRun {
  int code = -1;
  std::string out;
};

class Farm : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    ::setenv("CYCLONEDDS_URI", ("file://" + SourcePath("configs/dds/loopback.xml")).c_str(), 1);
  }
  // A small procedural G1 library (about 2 windows of 5 s per clip).
  void MakeLibrary(int clips) {
    const std::string gen = "'" + cluster::ServiceBinary("heft") + "' motion generate --out '" + dir_.File("lib") +
                            "' --count " + std::to_string(clips) + " --seed 7 --overwrite > /dev/null 2>&1";
    ASSERT_EQ(std::system(gen.c_str()), 0);
  }
  void SetUp() override { MakeLibrary(3); }
  std::vector<std::string> Base() const {
    return {cluster::ServiceBinary("labeler"), "--domain", std::to_string(domain_), "--timeout", "20"};
  }
  ChildProcess Start(std::vector<std::string> args, const std::string& log) {
    auto argv = Base();
    argv.insert(argv.end(), args.begin(), args.end());
    return ChildProcess::Spawn(argv, dir_.File(log));
  }
  ChildProcess Coordinator(double lease_s = 2.0) {
    return Start({"coordinator", "--db", dir_.File("jobs.db"), "--lease", std::to_string(lease_s)}, "coordinator.log");
  }
  // Runs a CLI command to completion and returns its exit code and stdout+stderr.
  CliRun Cli(const std::vector<std::string>& args) {
    std::string cmd;
    for (const auto& a : Base()) cmd += "'" + a + "' ";
    for (const auto& a : args) cmd += "'" + a + "' ";
    cmd += "2>&1";
    CliRun r;
    FILE* p = ::popen(cmd.c_str(), "r");
    char buf[512];
    while (std::fgets(buf, sizeof(buf), p) != nullptr) r.out += buf;
    const int status = ::pclose(p);
    r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
  }
  std::string Submit(const std::string& grid = "30:0:5") {
    const CliRun r =
        Cli({"submit", "--motions", dir_.File("lib"), "--expert", "builtin:reference", "--robot", "g1", "--grid", grid});
    EXPECT_EQ(r.code, 0) << r.out;
    std::string id = r.out.substr(0, r.out.find('\n'));
    return id;
  }
  JobInfo Job(const std::string& id) { return JobStore::Open(dir_.File("jobs.db"))->GetJob(id); }
  bool WaitFor(const std::function<bool()>& done, double timeout_s) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < deadline) {
      if (done()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return done();
  }
  // The in-process Algorithm 1 on the same library and expert.
  config::PayloadCapsFile Reference() {
    auto robot = RobotModel::Load(SourcePath("configs/robots/g1.textproto"));
    auto set = MotionLibrary::Open(dir_.File("lib"))->LoadSet();
    SearchSettings s;
    WindowLabeler labeler(BuiltinExpertEnvConfig("g1"), robot, set, std::make_shared<ReferencePoseExpert>(), s);
    return LabelAllInProcess(labeler, "builtin:reference");
  }

  TempDir dir_;
  int domain_ = 62;
};

TEST_F(Farm, CapsEqualTheInProcessAlgorithmWindowForWindow) {
  auto coordinator = Coordinator(10.0);
  auto w1 = Start({"worker", "--id", "w1"}, "w1.log");
  auto w2 = Start({"worker", "--id", "w2"}, "w2.log");
  const std::string job = Submit();
  ASSERT_EQ(job.rfind("job-", 0), 0u) << job;
  ASSERT_TRUE(WaitFor([&] { return Job(job).state == JobState::kDone; }, 180)) << Cli({"status", job}).out;
  const CliRun status = Cli({"status", job});
  EXPECT_NE(status.out.find("done"), std::string::npos) << status.out;
  EXPECT_NE(status.out.find("windows"), std::string::npos) << status.out;
  ASSERT_EQ(Cli({"results", job, "--out", dir_.File("caps.pb")}).code, 0);
  const auto farm = ReadCapsFile(dir_.File("caps.pb"));
  const auto ref = Reference();
  ASSERT_EQ(farm.motions_size(), ref.motions_size());
  int windows = 0;
  for (int m = 0; m < ref.motions_size(); ++m) {
    EXPECT_EQ(farm.motions(m).motion(), ref.motions(m).motion());
    ASSERT_EQ(farm.motions(m).cap_kg_size(), ref.motions(m).cap_kg_size());
    for (int w = 0; w < ref.motions(m).cap_kg_size(); ++w, ++windows) {
      EXPECT_EQ(farm.motions(m).cap_kg(w), ref.motions(m).cap_kg(w)) << farm.motions(m).motion() << " window " << w;
    }
  }
  EXPECT_GT(windows, 0);
  // The comparison means something only if the labels vary.
  std::set<double> distinct;
  for (const auto& m : ref.motions()) distinct.insert(m.cap_kg().begin(), m.cap_kg().end());
  EXPECT_GE(distinct.size(), 2u) << "every window got the same cap: the test expert/env do not discriminate";
  EXPECT_EQ(farm.load_grid(), ref.load_grid());
  EXPECT_EQ(farm.search_method(), "linear");
  EXPECT_EQ(farm.search_method(), ref.search_method());
  EXPECT_EQ(farm.motion_library(), dir_.File("lib"));
  EXPECT_EQ(farm.window_s(), 5.0);
  // Both workers took part.
  std::set<std::string> workers;
  for (const auto& r : JobStore::Open(dir_.File("jobs.db"))->Results(job)) workers.insert(r.worker);
  EXPECT_EQ(workers.size(), 2u);
  // A plot of one motion's caps with sampled training loads.
  const CliRun plot = Cli({"plot", job, "--motion", ref.motions(0).motion(), "--out", dir_.File("trace.svg")});
  EXPECT_EQ(plot.code, 0) << plot.out;
  std::ifstream svg(dir_.File("trace.svg"));
  std::string head(4, '\0');
  svg.read(head.data(), 4);
  EXPECT_EQ(head, "<svg");
}

TEST_F(Farm, SurvivesAKilledWorkerACoordinatorRestartAndARacedLease) {
  domain_ = 64;
  MakeLibrary(10);
  auto coordinator = Coordinator(2.0);
  const std::string job = Submit();
  const int total = Job(job).total;
  ASSERT_GE(total, 12);

  // 1. kill -9 a worker holding a lease: its task goes back to the queue.
  auto a = Start({"worker", "--id", "a"}, "a.log");
  ASSERT_TRUE(WaitFor([&] { return Job(job).leased > 0; }, 60));
  a.Signal(SIGKILL);
  ASSERT_TRUE(a.Wait(10));
  const int done_at_kill = Job(job).done;

  // 2. Two workers race on one expired lease: b is paused holding a lease
  // past its expiry, c takes the task over, then b resumes and reports
  // too: one result is kept, the duplicate counted.
  auto b = Start({"worker", "--id", "b"}, "b.log");
  ASSERT_TRUE(WaitFor([&] {
    const auto j = Job(job);
    return j.leased > 0 && j.done > done_at_kill;
  }, 60));
  b.Signal(SIGSTOP);
  std::this_thread::sleep_for(std::chrono::milliseconds(2500));  // b's lease expires
  auto c = Start({"worker", "--id", "c"}, "c.log");
  ASSERT_TRUE(WaitFor([&] { return Job(job).done > done_at_kill + 2; }, 60));
  b.Signal(SIGCONT);
  ASSERT_TRUE(WaitFor([&] { return Job(job).duplicates >= 1; }, 30)) << "no duplicate result counted";
  ASSERT_NE(Job(job).state, JobState::kDone) << "too few windows left for the restart part";

  // 3. kill -9 the coordinator mid-job and restart it on the same store.
  const auto before = JobStore::Open(dir_.File("jobs.db"))->Results(job);
  coordinator.Signal(SIGKILL);
  ASSERT_TRUE(coordinator.Wait(10));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  coordinator = Coordinator(2.0);

  ASSERT_TRUE(WaitFor([&] { return Job(job).state == JobState::kDone; }, 180)) << Cli({"status", job}).out;
  const auto after = JobStore::Open(dir_.File("jobs.db"))->Results(job);
  // Every window labeled exactly once; nothing finished before the restart lost or changed.
  ASSERT_EQ(static_cast<int>(after.size()), total);
  for (int i = 0; i < total; ++i) EXPECT_EQ(after[i].task_index, i);
  for (const auto& r : before) {
    EXPECT_EQ(after[r.task_index].cap_kg, r.cap_kg);
    EXPECT_EQ(after[r.task_index].worker, r.worker);
  }
  // ... and they equal the in-process labels.
  ASSERT_EQ(Cli({"results", job, "--out", dir_.File("caps.pb")}).code, 0);
  const auto farm = ReadCapsFile(dir_.File("caps.pb"));
  const auto ref = Reference();
  for (int m = 0; m < ref.motions_size(); ++m) {
    for (int w = 0; w < ref.motions(m).cap_kg_size(); ++w) EXPECT_EQ(farm.motions(m).cap_kg(w), ref.motions(m).cap_kg(w));
  }
}

TEST_F(Farm, BadSubmissionsAreClearErrorsAndNothingStoredIsLost) {
  domain_ = 66;
  auto coordinator = Coordinator();
  const std::string job = Submit("30:0:10");
  ASSERT_EQ(job.rfind("job-", 0), 0u);
  auto expect_error = [&](std::vector<std::string> args, const std::string& text) {
    const CliRun r = Cli(args);
    EXPECT_EQ(r.code, 2) << r.out;
    EXPECT_NE(r.out.find(text), std::string::npos) << "expected '" << text << "' in: " << r.out;
  };
  expect_error({"submit", "--motions", dir_.File("nope"), "--expert", "builtin:hold"}, "no such motion library");
  expect_error({"submit", "--motions", dir_.File("lib"), "--expert", dir_.File("missing.ckpt")}, "no such checkpoint");
  // A checkpoint for the other robot.
  {
    Checkpoint c;
    c.manifest.set_robot("l7");
    c.manifest.set_num_joints(29);
    WriteCheckpoint(dir_.File("l7.ckpt"), c);
  }
  expect_error({"submit", "--motions", dir_.File("lib"), "--expert", dir_.File("l7.ckpt"), "--robot", "g1"},
               "robot 'l7'");
  expect_error({"submit", "--motions", dir_.File("lib"), "--expert", "builtin:hold", "--grid", "30:0:-5"}, "30:0:-5");
  expect_error({"submit", "--motions", dir_.File("lib"), "--expert", "builtin:hold", "--grid", "thirty"}, "thirty");
  expect_error({"submit", "--motions", dir_.File("lib"), "--expert", "builtin:hold", "--robot", "l7"}, "robot");
  expect_error({"results", "job-9999", "--out", dir_.File("x.pb")}, "job-9999");
  expect_error({"results", job, "--out", dir_.File("x.pb")}, "not done");  // no workers ran
  // The first job is intact.
  const auto jobs = JobStore::Open(dir_.File("jobs.db"))->ListJobs();
  ASSERT_EQ(jobs.size(), 1u);
  EXPECT_EQ(jobs[0].id, job);
  EXPECT_GT(jobs[0].total, 0);
  EXPECT_FALSE(fs::exists(dir_.File("x.pb")));
}

}  // namespace
}  // namespace heft::labeler
