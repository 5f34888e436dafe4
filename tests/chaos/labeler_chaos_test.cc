// The chaos soak's parts: the seeded fault schedule, the per-job invariant
// check (which must catch each kind of wrong result), and a 2-minute soak of
// the real labeler farm (coordinator, 2 workers, SQLite, Cyclone DDS on
// loopback) under kills, pauses, duplicated submits and an intruder.
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "heft/chaos/cluster_chaos.h"
#include "heft/chaos/fault_schedule.h"
#include "heft/chaos/labeler_chaos.h"
#include "heft/common/error.h"
#include "heft/common/mount_namespace.h"
#include "tests/testing/test_paths.h"

namespace heft::chaos {
namespace {

TEST(FaultSchedule, IsAFunctionOfTheSeedInTimeOrderAndCoversKindsAndTargets) {
  FaultScheduleOptions o;
  o.duration_s = 120;
  o.num_targets = 3;
  const auto a = DrawFaultSchedule(7, o);
  const auto b = DrawFaultSchedule(7, o);
  const auto c = DrawFaultSchedule(8, o);
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].at_s, b[i].at_s);
    EXPECT_EQ(a[i].kind, b[i].kind);
    EXPECT_EQ(a[i].target, b[i].target);
    EXPECT_EQ(a[i].hold_s, b[i].hold_s);
  }
  EXPECT_TRUE(a.size() != c.size() || a[0].at_s != c[0].at_s) << "another seed gave the same schedule";
  // About duration / mean interval faults (115 s / 6 s); every kind, in time order, inside the window.
  EXPECT_GE(a.size(), 8u);
  EXPECT_LE(a.size(), 40u);
  std::set<FaultKind> kinds;
  std::set<std::pair<FaultKind, int>> hit;
  for (size_t i = 0; i < a.size(); ++i) {
    EXPECT_GE(a[i].at_s, o.first_s);
    EXPECT_LT(a[i].at_s, o.duration_s);
    if (i > 0) {
      EXPECT_GE(a[i].at_s, a[i - 1].at_s);
    }
    EXPECT_GE(a[i].hold_s, o.min_hold_s);
    EXPECT_LE(a[i].hold_s, o.max_hold_s);
    EXPECT_GE(a[i].target, 0);
    EXPECT_LT(a[i].target, o.num_targets);
    kinds.insert(a[i].kind);
    hit.insert({a[i].kind, a[i].target});
  }
  EXPECT_EQ(kinds.size(), o.kinds.size());
  // Kills and pauses hit every service.
  for (int t = 0; t < o.num_targets; ++t) {
    EXPECT_TRUE(hit.count({FaultKind::kKill, t})) << "no kill of target " << t;
    EXPECT_TRUE(hit.count({FaultKind::kPause, t})) << "no pause of target " << t;
  }
  EXPECT_EQ(DescribeFault({12.25, FaultKind::kKill, 1, 1.5}, {"coordinator", "worker-0"}),
            "kill -9 of worker-0 (down 1.5 s) at 12.2 s");
}

TEST(FaultSchedule, BadOptionsNameTheOption) {
  auto message = [](const FaultScheduleOptions& o) {
    try {
      DrawFaultSchedule(1, o);
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  FaultScheduleOptions o;
  o.mean_interval_s = 0;
  EXPECT_NE(message(o).find("mean_interval_s 0: expected > 0"), std::string::npos) << message(o);
  o = FaultScheduleOptions();
  o.num_targets = 0;
  EXPECT_NE(message(o).find("num_targets 0: expected >= 1"), std::string::npos) << message(o);
  o = FaultScheduleOptions();
  o.kinds.clear();
  EXPECT_NE(message(o).find("no fault kinds"), std::string::npos) << message(o);
  o = FaultScheduleOptions();
  o.max_hold_s = 0.1;
  EXPECT_NE(message(o).find("hold times [0.5, 0.1] s"), std::string::npos) << message(o);
}

// Two motions of 2 windows each, and a job that labeled them right.
struct JobFixture {
  config::PayloadCapsFile reference;
  labeler::JobInfo info;
  std::vector<labeler::TaskResultRow> rows;
  JobFixture() {
    for (const char* name : {"walk", "squat"}) {
      auto* m = reference.add_motions();
      m->set_motion(name);
      m->add_cap_kg(30);
      m->add_cap_kg(10);
    }
    info.id = "job-0001";
    info.state = labeler::JobState::kDone;
    info.total = 4;
    info.done = 4;
    for (int t = 0; t < 4; ++t) {
      labeler::TaskResultRow r;
      r.task_index = t;
      r.motion_name = t < 2 ? "walk" : "squat";
      r.window = t % 2;
      r.cap_kg = r.window == 0 ? 30 : 10;
      r.worker = "worker-0";
      rows.push_back(r);
    }
  }
  std::string Problems() const {
    std::string out;
    for (const auto& line : CheckJobResults(info, rows, reference, "intruder")) out += line + "\n";
    return out;
  }
};

TEST(CheckJobResults, PassesAJobThatMatchesAndCatchesEachWrongResult) {
  EXPECT_EQ(JobFixture().Problems(), "");
  {
    JobFixture j;
    j.rows[3].cap_kg = 15;
    EXPECT_NE(j.Problems().find("job-0001: squat window 1: cap 15 kg from worker-0, Algorithm 1 in process says 10 kg"),
              std::string::npos)
        << j.Problems();
  }
  {
    JobFixture j;
    j.rows.pop_back();
    EXPECT_NE(j.Problems().find("job-0001: task 3 has 0 results (expected 1)"), std::string::npos) << j.Problems();
  }
  {
    JobFixture j;
    j.rows.push_back(j.rows[1]);
    EXPECT_NE(j.Problems().find("job-0001: task 1 has 2 results (expected 1)"), std::string::npos) << j.Problems();
  }
  {
    JobFixture j;
    j.rows[0].worker = "intruder";
    EXPECT_NE(j.Problems().find("job-0001: task 0 holds the intruder's result"), std::string::npos) << j.Problems();
  }
  {
    JobFixture j;
    j.info.state = labeler::JobState::kFailed;
    j.info.done = 3;
    EXPECT_NE(j.Problems().find("job-0001: failed with 3 of 4 windows labeled"), std::string::npos) << j.Problems();
  }
  {
    JobFixture j;
    j.rows[2].motion_name = "run";
    EXPECT_NE(j.Problems().find("task 2 is run window 0, which the in-process labels do not have"), std::string::npos)
        << j.Problems();
  }
}

// Each kind of a soak's faults came at least once, and every fault whose
// recovery could show before the end was recovered from.
void ExpectEveryKindCameAndWasRecoveredFrom(const std::vector<FaultKind>& kinds,
                                            const FaultTally (&faults)[kNumFaultKinds]) {
  for (const FaultKind kind : kinds) {
    const FaultTally& t = faults[static_cast<int>(kind)];
    EXPECT_GE(t.injected, 1) << FaultKindName(kind);
    EXPECT_EQ(t.recovered + t.overtaken, t.injected) << FaultKindName(kind);
  }
}

// A run folder that outlives the test when it fails (its logs).
std::string KeptDir(const std::string& name) {
  return (std::filesystem::temp_directory_path() / ("heft_chaos_" + name + "_" + std::to_string(::getpid()))).string();
}

// The ctest soak: 2 minutes of faults on the real farm. Every invariant
// holds, every kind of fault came, and the farm recovered from each one
// whose recovery could show before the end.
TEST(LabelerChaos, TwoMinuteSoakKeepsEveryInvariant) {
  const testing::TempDir dir;
  LabelerChaosOptions o;
  o.minutes = 2;
  o.seed = 1;
  o.dir = KeptDir("labeler_soak");
  o.domain = 95;
  o.settle_timeout_s = 240;
  const LabelerChaosReport r = RunLabelerChaos(o);
  std::printf("%s", FormatLabelerChaosReport(r).c_str());
  EXPECT_TRUE(r.ok()) << "logs kept in " << o.dir;
  ExpectEveryKindCameAndWasRecoveredFrom(LabelerFaultKinds(), r.faults);
  EXPECT_GE(r.integrity_checks, 3) << "no coordinator kill was checked";
  EXPECT_GE(r.jobs, 1);
  if (r.ok() && !::testing::Test::HasFailure()) std::filesystem::remove_all(o.dir);
}

// The soak catches a farm that is wrong: workers whose every label is wrong
// (on the grid, so the coordinator takes them) break the labels invariant,
// named per window.
TEST(LabelerChaos, ASoakOfWorkersWithWrongLabelsReportsThemBroken) {
  const testing::TempDir dir;
  LabelerChaosOptions o;
  o.minutes = 0.25;
  o.seed = 2;
  o.dir = dir.File("soak");
  o.domain = 96;
  o.settle_timeout_s = 240;
  o.worker_env = {"HEFT_FAULT_WRONG_LABELS=1"};
  const LabelerChaosReport r = RunLabelerChaos(o);
  std::printf("%s", FormatLabelerChaosReport(r).c_str());
  EXPECT_FALSE(r.ok());
  bool wrong_cap = false;
  for (const auto& line : r.broken) wrong_cap |= line.find("Algorithm 1 in process says") != std::string::npos;
  EXPECT_TRUE(wrong_cap) << "no broken line names a wrong cap";
}

std::string g_mount_skip_reason;

// The cluster soak on the real trainer: param_server, learner, 2 rollout
// workers, 2 minutes of kills, pauses, an intruder, param_server kills in
// the middle of a write and its store on a full disk (when this binary has
// a mount namespace of its own: main).
TEST(ClusterChaos, TwoMinuteSoakKeepsEveryInvariantAndTheLearnerFinishes) {
  ClusterChaosOptions o;
  o.disk_full = InOwnMountNamespace();
  if (!o.disk_full) std::printf("full-disk faults left out: %s\n", g_mount_skip_reason.c_str());
  o.minutes = 2;
  o.seed = 1;
  o.dir = KeptDir("cluster_soak");
  o.domain = 97;
  o.settle_timeout_s = 420;
  const ClusterChaosReport r = RunClusterChaos(o);
  std::printf("%s", FormatClusterChaosReport(r).c_str());
  EXPECT_TRUE(r.ok()) << "logs kept in " << o.dir;
  ExpectEveryKindCameAndWasRecoveredFrom(ClusterFaultKinds(o.disk_full), r.faults);
  EXPECT_EQ(r.iterations, r.budget);
  EXPECT_GT(r.versions_verified, 0);
  // (A later learner incarnation's result need not hold any: its counts start anew.)
  EXPECT_GT(r.rejections_seen, 0) << "no intruder's or replayed chunk was seen rejected";
  if (o.disk_full) {
    EXPECT_GT(r.disk_full_refusals, 0) << "no upload met the full disk";
  }
  if (r.ok() && !::testing::Test::HasFailure()) std::filesystem::remove_all(o.dir);
}

}  // namespace
}  // namespace heft::chaos

// Re-executes this binary in a mount namespace of its own (as root), where
// the cluster soak mounts its param store's tmpfs; without one, the soak
// runs without full-disk faults and says why.
int main(int argc, char** argv) {
  heft::ReexecInOwnMountNamespace(argc, argv, &heft::chaos::g_mount_skip_reason);
  ::testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
