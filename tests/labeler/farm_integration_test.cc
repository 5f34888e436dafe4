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
#include "heft/common/checksum.h"
#include "heft/common/paths.h"
#include "heft/labeler/coordinator.h"
#include "heft/labeler/farm_topics.h"
#include "heft/labeler/farm_worker.h"
#include "heft/labeler/job_store.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/procedural.h"
#include "heft/rl/checkpoint.h"
#include "heft/motion/csv_import.h"
#include "heft/robot/robot_model.h"
#include "heft/transport/dds_bus.h"
#include "heft/transport/topics.h"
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
  ChildProcess Start(std::vector<std::string> args, const std::string& log, const std::vector<std::string>& env = {}) {
    auto argv = Base();
    argv.insert(argv.end(), args.begin(), args.end());
    return ChildProcess::Spawn(argv, dir_.File(log), env);
  }
  ChildProcess Coordinator(double lease_s = 2.0, int max_attempts = 3) {
    return Start({"coordinator", "--db", dir_.File("jobs.db"), "--lease", std::to_string(lease_s), "--max-attempts",
                  std::to_string(max_attempts)},
                 "coordinator.log");
  }
  std::string Log(const std::string& name) {
    std::ifstream in(dir_.File(name));
    return std::string(std::istreambuf_iterator<char>(in), {});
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

TEST(FarmWorkerExpert, ACheckpointRewrittenAfterTheSubmitIsAnErrorNamingTheFileAndBothCrcs) {
  TempDir dir;
  const std::string path = dir.File("expert.ckpt");
  // Real checkpoints of the same size (a retrained expert): they end in
  // their own CRC-32, so their whole-file CRC-32s are equal.
  Checkpoint submitted;
  submitted.manifest.set_robot("g1");
  submitted.tensors["w"] = HostTensor{{2}, {1, 2}};
  Checkpoint retrained = submitted;
  retrained.tensors["w"] = HostTensor{{2}, {1, 3}};
  WriteCheckpoint(path, submitted);
  const uint32_t submitted_crc32 = Crc32(ReadFileBytes(path));
  LabelJobSpec spec;
  spec.set_expert(path);
  spec.set_expert_crc64(Crc64(ReadFileBytes(path)));
  CheckJobExpertUnchanged(spec);  // unchanged: passes
  WriteCheckpoint(path, retrained);
  ASSERT_EQ(Crc32(ReadFileBytes(path)), submitted_crc32);
  const std::string error = testing::ErrorOf([&] { CheckJobExpertUnchanged(spec); });
  EXPECT_NE(error.find(path), std::string::npos) << error;
  EXPECT_NE(error.find("changed since the job was submitted"), std::string::npos) << error;
  EXPECT_NE(error.find(fmt::format("{:#018x}", Crc64(ReadFileBytes(path)))), std::string::npos) << error;
  EXPECT_NE(error.find(fmt::format("{:#018x}", spec.expert_crc64())), std::string::npos) << error;
  // A job an older heft stored (expert_crc32 only) still catches a foreign file.
  LabelJobSpec old = spec;
  old.clear_expert_crc64();
  old.set_expert_crc32(submitted_crc32);
  CheckJobExpertUnchanged(old);
  WriteFileAtomically(path, "not a checkpoint");
  EXPECT_NE(testing::ErrorOf([&] { CheckJobExpertUnchanged(old); }).find("CRC-32"), std::string::npos);
  // A missing checkpoint names it too; built-in experts have no file.
  fs::remove(path);
  EXPECT_NE(testing::ErrorOf([&] { CheckJobExpertUnchanged(spec); }).find(path), std::string::npos);
  spec.set_expert("builtin:hold");
  spec.clear_expert_crc64();
  CheckJobExpertUnchanged(spec);
}

TEST(CoordinatorSubmit, IsCheckedLikeTheCliAsFarAsItCanBeWithoutTheFiles) {
  ControlRequest ok;
  ok.set_op(ControlRequest::SUBMIT);
  auto* spec = ok.mutable_spec();
  spec->set_motions("/lib");
  spec->set_expert("/runs/expert.ckpt");
  spec->set_expert_crc64(1234);
  spec->set_robot("g1");
  spec->set_robot_spec("/configs/robots/g1.textproto");
  for (int i = 0; i < 2; ++i) {
    auto* t = ok.add_tasks();
    t->set_task_index(i);
    t->set_motion_index(0);
    t->set_motion_name("walk");
    t->set_window(i);
  }
  ValidateSubmit(ok);
  auto error = [&](const std::function<void(ControlRequest&)>& edit) {
    ControlRequest r = ok;
    edit(r);
    return testing::ErrorOf([&] { ValidateSubmit(r); });
  };
  EXPECT_NE(error([](ControlRequest& r) { r.clear_tasks(); }).find("field tasks: empty"), std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.mutable_tasks(1)->clear_motion_name(); }).find("tasks[1].motion_name: empty"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.mutable_tasks(1)->set_task_index(5); }).find("tasks[1]: task_index 5"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.mutable_spec()->set_window_s(5.01); }).find("window_s: value 5.01"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.mutable_spec()->set_ramp_s(std::nan("")); }).find("ramp_s: value nan"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.mutable_spec()->set_load_grid("300:0:5"); }).find("300:0:5"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.mutable_spec()->set_load_grid("thirty"); }).find("thirty"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.mutable_spec()->set_method("random"); }).find("random"), std::string::npos);
  EXPECT_EQ(error([](ControlRequest& r) {
              r.mutable_spec()->clear_expert_crc64();
              r.mutable_spec()->set_expert_crc32(99);
            }),
            "")
      << "an older client's submit (expert_crc32 only) is accepted";
  EXPECT_NE(error([](ControlRequest& r) {
              r.mutable_spec()->clear_expert_crc64();
              r.mutable_spec()->clear_expert_crc32();
            }).find("field expert_crc64"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.mutable_spec()->clear_motions(); }).find("motions"), std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.set_submit_key(""); }).find("field submit_key: '': expected 1 to 128"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.set_submit_key(std::string(129, 'k')); }).find("got 129"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.set_submit_key("k\n"); }).find("field submit_key: 'k\\x0a': character 0x0a"),
            std::string::npos);
  EXPECT_NE(error([](ControlRequest& r) { r.set_submit_key(std::string(200, 'k')); }).find(std::string(40, 'k') + "...'"),
            std::string::npos);
  EXPECT_EQ(error([](ControlRequest& r) { r.set_submit_key("run-2026.12_24:a"); }), "");
  EXPECT_EQ(error([](ControlRequest& r) {
              r.mutable_spec()->set_expert("builtin:hold");
              r.mutable_spec()->clear_expert_crc64();
            }),
            "");
}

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
  const CliRun results = Cli({"results", job, "--out", dir_.File("caps.pb")});
  ASSERT_EQ(results.code, 0) << results.out;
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
  // too: one result is kept, the duplicate counted. (b plays a worker cut
  // off from the coordinator's messages, which never hears that its lease
  // was revoked: a worker that hears it stops and sends nothing.)
  // a's lease is swept first (it counts in `leased` until then), so that
  // below `leased` counts b's alone.
  ASSERT_TRUE(WaitFor([&] { return Job(job).leased == 0; }, 30)) << "a's lease was never swept";
  auto b = Start({"worker", "--id", "b"}, "b.log", {"HEFT_FAULT_IGNORE_REVOCATIONS=1"});
  ASSERT_TRUE(WaitFor([&] { return Job(job).done > done_at_kill; }, 60));
  // Paused while it holds a lease: checked with b stopped and its last
  // message given time to land, so it cannot report in between (a check
  // before the pause could see a lease b finishes before the signal).
  ASSERT_TRUE(WaitFor([&] {
    b.Signal(SIGSTOP);
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    if (Job(job).leased > 0) return true;
    b.Signal(SIGCONT);
    return false;
  }, 60)) << "b was never paused holding a lease";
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

// A worker with --hub-lost-exit-s keeps serving while its coordinator is
// matched, and exits 75 (naming the coordinator and the option) once it
// has been gone that long, so that a restart resolves the coordinator's
// name again (heft/cluster/hub_watch.h).
TEST_F(Farm, AWorkerWhoseCoordinatorStaysAwayExitsForARestart) {
  domain_ = 86;
  auto coordinator = Coordinator(2.0);
  auto worker = Start({"worker", "--id", "w", "--hub-lost-exit-s", "3"}, "w.log");
  // Well past 3 s with the coordinator matched: the worker stays.
  std::this_thread::sleep_for(std::chrono::seconds(8));
  ASSERT_TRUE(worker.running()) << Log("w.log");
  coordinator.Signal(SIGKILL);
  ASSERT_TRUE(coordinator.Wait(10));
  // Cyclone's lease (10 s) ends the match, then 3 s more.
  ASSERT_TRUE(worker.Wait(90)) << "the worker outlived its coordinator; " << Log("w.log");
  EXPECT_EQ(worker.exit_code(), 75) << worker.Describe();
  EXPECT_NE(Log("w.log").find("w: no labeler coordinator matched for 3 s (--hub-lost-exit-s): exiting"),
            std::string::npos)
      << Log("w.log");
}

TEST_F(Farm, CancellingARunningJobRevokesItsLeasesAtOnceAndKeepsItsResults) {
  domain_ = 80;
  MakeLibrary(6);
  // A long lease: without the revocation the worker would go on for 60 s.
  auto coordinator = Coordinator(60.0);
  const std::string job = Submit();
  // 16 windows per lease: when the cancel lands the worker holds leases it
  // has not begun, so "revoked before it started" is logged however the
  // revocation and the current window's end race (a revocation arriving as
  // the last window of a 2-lease grant finished left neither line, seen on
  // a loaded 2-core machine).
  auto w = Start({"worker", "--id", "w", "--tasks-per-lease", "16"}, "w.log");
  ASSERT_TRUE(WaitFor([&] { return Job(job).done >= 1 && Job(job).leased >= 3; }, 90)) << Cli({"status", job}).out;
  const CliRun cancel = Cli({"cancel", job});
  ASSERT_EQ(cancel.code, 0) << cancel.out;
  EXPECT_NE(cancel.out.find("cancelled"), std::string::npos) << cancel.out;
  const int done_at_cancel = Job(job).done;
  // The worker hears of it within a second or two (not at lease expiry)
  // and stops mid-window: nothing more is leased or labeled for the job.
  // It stopped its window: mid-rollout (LabelStopped, logged "revoked: ...
  // stopped at step") or, for a lease of the grant not yet begun, before it.
  ASSERT_TRUE(WaitFor([&] {
    const std::string log = Log("w.log");
    return log.find("stopped at step") != std::string::npos ||
           log.find("revoked before it started") != std::string::npos;
  }, 10)) << Log("w.log");
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const JobInfo after = Job(job);
  EXPECT_EQ(after.state, JobState::kCancelled);
  EXPECT_EQ(after.leased, 0);
  EXPECT_LE(after.done, done_at_cancel + 1);  // at most a result already on the wire
  EXPECT_GE(after.done, 1);                  // the results before the cancel are kept
  EXPECT_EQ(static_cast<int>(JobStore::Open(dir_.File("jobs.db"))->Results(job).size()), after.done);
  // The worker keeps serving: a new job is labeled to the end.
  const std::string next = Submit("30:0:15");
  ASSERT_TRUE(WaitFor([&] { return Job(next).state == JobState::kDone; }, 180)) << Cli({"status", next}).out;
  const CliRun results = Cli({"results", job, "--out", dir_.File("x.pb")});
  EXPECT_EQ(results.code, 2);
  EXPECT_NE(results.out.find("cancelled"), std::string::npos) << results.out;
}

TEST_F(Farm, AWindowThatCannotBeLabeledIsRetriedThenFailsTheJobNamingTheError) {
  domain_ = 82;
  MakeLibrary(2);
  auto coordinator = Coordinator(5.0, /*max_attempts=*/2);
  const std::string job = Submit();
  const int total = Job(job).total;
  // Damage the library after the submit: the last clip's record is cut
  // short, so its windows cannot be loaded on any worker.
  std::string shard;
  for (const auto& e : fs::directory_iterator(dir_.File("lib"))) {
    if (e.path().filename().string().rfind("shard-", 0) == 0) shard = e.path().string();
  }
  ASSERT_FALSE(shard.empty());
  fs::resize_file(shard, fs::file_size(shard) - 64);
  auto w1 = Start({"worker", "--id", "w1"}, "w1.log");
  auto w2 = Start({"worker", "--id", "w2"}, "w2.log");
  ASSERT_TRUE(WaitFor([&] { return Job(job).state == JobState::kFailed; }, 180)) << Cli({"status", job}).out;
  const JobInfo info = Job(job);
  EXPECT_GT(info.failed, 0);
  EXPECT_GT(info.done, 0) << "the undamaged clip's windows are labeled";
  EXPECT_EQ(info.done + info.failed, total);
  const auto failures = JobStore::Open(dir_.File("jobs.db"))->Failures(job);
  ASSERT_EQ(static_cast<int>(failures.size()), info.failed);
  for (const auto& f : failures) {
    EXPECT_EQ(f.attempts, 2) << f.error;
    EXPECT_NE(f.error.find("attempt 2 of 2"), std::string::npos) << f.error;
  }
  const CliRun status = Cli({"status", job});
  EXPECT_NE(status.out.find("failed"), std::string::npos) << status.out;
  const CliRun results = Cli({"results", job, "--out", dir_.File("caps.pb")});
  EXPECT_EQ(results.code, 2) << results.out;
  EXPECT_NE(results.out.find("could not be labeled"), std::string::npos) << results.out;
  EXPECT_NE(results.out.find(failures[0].motion_name), std::string::npos) << results.out;
  EXPECT_FALSE(fs::exists(dir_.File("caps.pb")));
}

TEST_F(Farm, MalformedMessagesOnEveryTopicAreCountedAndTheFarmKeepsServing) {
  domain_ = 84;
  auto coordinator = Coordinator(10.0);
  const std::string job = Submit("30:0:15");
  {
    // Another process on the farm's domain sends junk and lies.
    auto bus = transport::MakeDdsBus(domain_);
    auto control = bus->CreateWriter(kControlTopic, FarmQos());
    auto requests = bus->CreateWriter(kLeaseRequestTopic, FarmQos());
    auto renewals = bus->CreateWriter(kLeaseRenewalTopic, FarmQos());
    auto results = bus->CreateWriter(kResultTopic, FarmQos());
    ASSERT_TRUE(WaitFor([&] { return results->matched_readers() > 0 && control->matched_readers() > 0; }, 20));
    const std::string junk = "\xff\xff\xff\xff not protobuf";
    for (auto* w : {control.get(), requests.get(), renewals.get(), results.get()}) EXPECT_TRUE(w->Write("x", junk));
    // Well-formed but wrong: a cap off the grid, a result without a lease, an unknown job, a negative
    // cap, a renewal of leases nobody holds, a lease request for 10^6 tasks.
    TaskResult r;
    r.set_job_id(job);
    r.set_task_index(0);
    r.set_lease_id(1);
    r.set_worker_id("liar");
    r.set_rollouts(1);
    r.set_cap_kg(12.5);
    EXPECT_TRUE(results->Write("liar", r.SerializeAsString()));
    r.set_cap_kg(15);  // on the grid, but nobody leased the liar anything
    EXPECT_TRUE(results->Write("liar", r.SerializeAsString()));
    r.set_cap_kg(-5);
    EXPECT_TRUE(results->Write("liar", r.SerializeAsString()));
    r.set_cap_kg(15);
    r.set_job_id("job-9999");
    EXPECT_TRUE(results->Write("liar", r.SerializeAsString()));
    LeaseRenewal renewal;
    renewal.set_worker_id("liar");
    renewal.add_lease_ids(424242);
    EXPECT_TRUE(renewals->Write("liar", renewal.SerializeAsString()));
    LeaseRequest greedy;
    greedy.set_worker_id("greedy");
    greedy.set_max_tasks(1000000);
    EXPECT_TRUE(requests->Write("greedy", greedy.SerializeAsString()));
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  // The greedy lease got at most the coordinator's clamp (16) and expires;
  // nothing the liar said was stored.
  EXPECT_LE(Job(job).leased, 16);
  EXPECT_EQ(Job(job).done, 0);
  const CliRun status = Cli({"status", job});
  EXPECT_EQ(status.code, 0) << status.out;
  // A real worker finishes the job with the true labels.
  auto w = Start({"worker", "--id", "w"}, "w.log");
  ASSERT_TRUE(WaitFor([&] { return Job(job).state == JobState::kDone; }, 180)) << Cli({"status", job}).out;
  for (const auto& row : JobStore::Open(dir_.File("jobs.db"))->Results(job)) {
    EXPECT_NE(row.worker, "liar");
    EXPECT_TRUE(row.cap_kg == 30 || row.cap_kg == 15 || row.cap_kg == 0) << row.cap_kg;
  }
  const std::string log = Log("coordinator.log");
  EXPECT_NE(log.find("does not parse"), std::string::npos) << log;
  EXPECT_NE(log.find("not a load of job"), std::string::npos) << log;
  EXPECT_NE(log.find("from liar on lease 1, which was never its: rejected"), std::string::npos) << log;
  EXPECT_NE(log.find("job id 'job-9999': no such job"), std::string::npos) << log;
  EXPECT_NE(log.find("cap_kg: -5 is not a load"), std::string::npos) << log;
  EXPECT_NE(log.find("heft_labeler_lease_renewal that does not parse"), std::string::npos) << log;
}

// A submit whose reply is lost is retried with the same --request-id: the
// store keeps the key in the job's row, so the retry gets the first job
// back, also from a coordinator restarted in between (its reply cache is
// gone then). The same key with another job is an error, and so is a key
// that is not one.
TEST_F(Farm, ASubmitRetriedWithItsRequestIdMakesNoSecondJobAcrossACoordinatorRestart) {
  domain_ = 67;
  auto coordinator = Coordinator();
  // The job id is the last line (stdout; a note about an existing job goes
  // to stderr first).
  auto job_of = [](const CliRun& r) {
    std::string out = r.out;
    while (!out.empty() && out.back() == '\n') out.pop_back();
    return out.substr(out.rfind('\n') == std::string::npos ? 0 : out.rfind('\n') + 1);
  };
  auto submit = [&](const std::string& key, const std::string& grid) {
    return Cli({"submit", "--motions", dir_.File("lib"), "--expert", "builtin:reference", "--robot", "g1", "--grid",
                grid, "--request-id", key});
  };
  const CliRun first = submit("pipeline-7", "30:0:5");
  ASSERT_EQ(first.code, 0) << first.out;
  const std::string job = job_of(first);
  ASSERT_EQ(job.rfind("job-", 0), 0u) << first.out;
  const CliRun again = submit("pipeline-7", "30:0:5");
  EXPECT_EQ(again.code, 0) << again.out;
  EXPECT_EQ(job_of(again), job);
  coordinator.Signal(SIGKILL);
  ASSERT_TRUE(coordinator.Wait(10));
  coordinator = Coordinator();
  const CliRun after_restart = submit("pipeline-7", "30:0:5");
  EXPECT_EQ(after_restart.code, 0) << after_restart.out;
  EXPECT_EQ(job_of(after_restart), job);
  EXPECT_NE(Log("coordinator.log").find("job " + job + " again for submit key 'pipeline-7'"), std::string::npos)
      << Log("coordinator.log");
  EXPECT_NE(after_restart.out.find("request id 'pipeline-7' already made " + job + " (queued): no new job\n"),
            std::string::npos)
      << after_restart.out;
  // The same key for another job; keys that are not keys.
  const CliRun other = submit("pipeline-7", "30:0:10");
  EXPECT_EQ(other.code, 2) << other.out;
  EXPECT_NE(other.out.find("submit key 'pipeline-7' already made job " + job), std::string::npos) << other.out;
  const CliRun bad = submit("a key", "30:0:5");
  EXPECT_EQ(bad.code, 2) << bad.out;
  EXPECT_NE(bad.out.find("--request-id: 'a key': character 0x20 is not one of"), std::string::npos) << bad.out;
  const CliRun empty = submit("", "30:0:5");
  EXPECT_EQ(empty.code, 2) << empty.out;
  EXPECT_NE(empty.out.find("--request-id: '': expected 1 to 128 characters"), std::string::npos) << empty.out;
  // One job in all; a new key makes a new one.
  EXPECT_EQ(JobStore::Open(dir_.File("jobs.db"))->ListJobs().size(), 1u);
  const CliRun second = submit("pipeline-8", "30:0:5");
  EXPECT_EQ(second.code, 0) << second.out;
  EXPECT_NE(job_of(second), job);
  EXPECT_EQ(job_of(second).rfind("job-", 0), 0u) << second.out;
  EXPECT_EQ(JobStore::Open(dir_.File("jobs.db"))->ListJobs().size(), 2u);
  // A key's job stays its job once over, and the CLI says how to get a new one.
  ASSERT_EQ(Cli({"cancel", job}).code, 0);
  const CliRun over = submit("pipeline-7", "30:0:5");
  EXPECT_EQ(over.code, 0) << over.out;
  EXPECT_NE(over.out.find("already made " + job + " (cancelled): no new job; a new job needs a new --request-id"),
            std::string::npos)
      << over.out;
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
  expect_error({"submit", "--motions", dir_.File("lib"), "--expert", "builtin:hold", "--robot", "l7"},
               "library is for robot 'g1', --robot is 'l7'");
  // A library at 30 fps: the expert's env steps at 50 Hz.
  {
    auto robot = RobotModel::Load(SourcePath("configs/robots/g1.textproto"));
    auto lib = MotionLibrary::Open(dir_.File("lib"));
    const auto motion = lib->Load(0);
    const Clip slow = ResampleClip(*robot, *motion.clean, 30.0);
    MotionLibraryWriter writer(dir_.File("lib30"), lib->robot(), lib->joint_names(), lib->body_names(), 30.0);
    writer.Add(slow, nullptr, "resampled");
    writer.Finish();
  }
  expect_error({"submit", "--motions", dir_.File("lib30"), "--expert", "builtin:hold"}, "fps 30 differs");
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
