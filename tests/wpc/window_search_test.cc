#include "heft/wpc/window_search.h"

#include <cmath>
#include <set>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "tests/wpc/wpc_test_util.h"

namespace heft {
namespace {

using testing::ErrorOf;

// ---- Load grids ----

TEST(LoadGrid, ParsesHighLowStepIntoADescendingGrid) {
  EXPECT_EQ(ParseLoadGrid("30:0:5"), (std::vector<double>{30, 25, 20, 15, 10, 5, 0}));
  EXPECT_EQ(ParseLoadGrid("30:30:5"), (std::vector<double>{30}));
  EXPECT_EQ(ParseLoadGrid("10:0:2.5"), (std::vector<double>{10, 7.5, 5, 2.5, 0}));
  EXPECT_EQ(ParseLoadGrid("20:10:5"), (std::vector<double>{20, 15, 10}));
  // Kept to a microgram: no 0.09999999999999998.
  EXPECT_EQ(ParseLoadGrid("0.3:0:0.1"), (std::vector<double>{0.3, 0.2, 0.1, 0}));
  EXPECT_EQ(ParseLoadGrid("200:0:200"), (std::vector<double>{200, 0}));
  EXPECT_EQ(ParseLoadGrid("5.:0:.5").size(), 11u);
  EXPECT_EQ(SearchSettings().grid_kg, ParseLoadGrid("30:0:5"));
}

TEST(LoadGrid, FormatsBackToTheSpecItParsed) {
  EXPECT_EQ(FormatLoadGrid(ParseLoadGrid("30:0:5")), "30:0:5");
  EXPECT_EQ(FormatLoadGrid(ParseLoadGrid("10:0:2.5")), "10:0:2.5");
  EXPECT_EQ(FormatLoadGrid({12}), "12:12:1");
  for (const char* spec : {"30:0:5", "30:30:5", "0.3:0:0.1", "12:0:2", "7.5:1.5:0.25", "0.000002:0:0.000001"}) {
    const auto grid = ParseLoadGrid(spec);
    EXPECT_EQ(ParseLoadGrid(FormatLoadGrid(grid)), grid) << spec;
  }
}

TEST(LoadGrid, RejectsMalformedSpecsNamingSpecAndField) {
  const std::pair<const char*, const char*> cases[] = {
      {"", "load grid '': expected high:low:step in kg (e.g. 30:0:5), got 1 field"},
      {"30:0", "load grid '30:0': expected high:low:step in kg (e.g. 30:0:5), got 2 fields"},
      {"30:0:5:1", "got 4 fields"},
      {"30:x:5", "load grid '30:x:5': field low: value 'x': expected a plain decimal number of kg"},
      {"30:0:", "field step: value '': expected a plain decimal number"},
      {"1e2:0:5", "field high: value '1e2': expected a plain decimal number"},
      {"nan:0:5", "field high: value 'nan'"},
      {"inf:0:5", "field high: value 'inf'"},
      {" 30:0:5", "field high: value ' 30'"},
      {"30:0:5kg", "field step: value '5kg'"},
      {"3.0.0:0:5", "field high: value '3.0.0'"},
      {"-5:0:5", "load grid '-5:0:5': field high: value -5: expected a load >= 0 kg"},
      {"30:-5:5", "field low: value -5: expected a load >= 0 kg"},
      {"30:0:0", "load grid '30:0:0': field step: value 0: expected > 0 kg"},
      {"30:0:-5", "field step: value -5: expected > 0 kg"},
      {"0:30:5", "load grid '0:30:5': field high: value 0 is below low 30"},
      {"1500:0:5", "load grid '1500:0:5': field high: value 1500: expected <= 200 kg"},
      {"30:0:7", "load grid '30:0:7': field step: value 7: high - low = 30 kg is not a whole number of steps"},
      {"200:0:0.1", "load grid '200:0:0.1': 2001 candidates: expected at most 1000"},
  };
  for (const auto& [spec, message] : cases) {
    const std::string error = ErrorOf([&] { ParseLoadGrid(spec); });
    EXPECT_NE(error.find(message), std::string::npos) << "spec '" << spec << "' gave: " << error;
  }
}

TEST(LoadGrid, FormatRejectsGridsThatAreNotUniformAndDescending) {
  EXPECT_NE(ErrorOf([] { FormatLoadGrid({}); }).find("empty"), std::string::npos);
  EXPECT_NE(ErrorOf([] { FormatLoadGrid({30, 20, 5}); }).find("candidate [2] 5 kg"), std::string::npos);
  EXPECT_NE(ErrorOf([] { FormatLoadGrid({0, 5}); }).find("not uniform and descending"), std::string::npos);
}

TEST(SearchSettings, RejectsWindowsAndRampsOffTheControlStepAndUnorderedGrids) {
  EXPECT_EQ(ErrorOf([] { ValidateSearchSettings(SearchSettings(), 0.02); }), "");
  auto error = [](auto edit) {
    SearchSettings s;
    edit(s);
    return ErrorOf([&] { ValidateSearchSettings(s, 0.02); });
  };
  EXPECT_NE(error([](SearchSettings& s) { s.window_s = 5.01; }).find("field window_s: value 5.01"), std::string::npos);
  EXPECT_NE(error([](SearchSettings& s) { s.window_s = 0; }).find("field window_s"), std::string::npos);
  EXPECT_NE(error([](SearchSettings& s) { s.ramp_s = -1; }).find("field ramp_s: value -1"), std::string::npos);
  EXPECT_NE(error([](SearchSettings& s) { s.ramp_s = 0.03; }).find("field ramp_s"), std::string::npos);
  EXPECT_EQ(error([](SearchSettings& s) { s.ramp_s = 0; }), "");
  EXPECT_NE(error([](SearchSettings& s) { s.grid_kg = {}; }).find("field grid_kg: empty"), std::string::npos);
  EXPECT_NE(error([](SearchSettings& s) { s.grid_kg = {0, 5}; }).find("field grid_kg[1]: value 5"), std::string::npos);
  EXPECT_NE(error([](SearchSettings& s) { s.grid_kg = {250, 0}; }).find("grid_kg[0]: value 250"), std::string::npos);
  EXPECT_NE(error([](SearchSettings& s) { s.grid_kg = {30, 20, 5}; }).find("not uniform"), std::string::npos);
}

// ---- Window split ----

TEST(WindowSplit, CountsFullWindowsAndLabelsATrailingPartialOne) {
  EXPECT_EQ(NumWindows(10.0, 5.0), 2);
  EXPECT_EQ(NumWindows(12.0, 5.0), 3);   // 2 s tail
  EXPECT_EQ(NumWindows(5.02, 5.0), 2);   // one control step of tail
  EXPECT_EQ(NumWindows(4.98, 5.0), 1);
  EXPECT_EQ(NumWindows(5.0, 5.0), 1);
  EXPECT_EQ(NumWindows(0.02, 5.0), 1);
  EXPECT_EQ(NumWindows(0.0, 5.0), 0);
  // Float noise on an exact multiple is not a window.
  EXPECT_EQ(NumWindows(0.1 + 0.2 + 14.7, 5.0), 3);
  EXPECT_EQ(NumWindows(15.0 + 1e-9, 5.0), 3);
  EXPECT_EQ(ErrorOf([] { NumWindows(10.0, 0.0); }), "window_s 0 s: expected > 0");
}

TEST(WindowSplit, MatchesTheFrameArithmeticForEveryClipLength) {
  for (int frames = 1; frames <= 1300; ++frames) {
    const int last = frames - 1;
    const int expected = last / 250 + (last % 250 > 0 ? 1 : 0);
    ASSERT_EQ(NumWindows(last / 50.0, 5.0), expected) << frames << " frames";
    if (expected > 0) {
      EXPECT_EQ(ErrorOf([&] { WindowFrameRange(frames, 50, 5, 1, expected - 1); }), "") << frames;
    }
    EXPECT_NE(ErrorOf([&] { WindowFrameRange(frames, 50, 5, 1, expected); }), "") << frames;
  }
}

TEST(WindowSplit, RolloutsStartAtTheRampAndEndAtTheWindowOrClipEnd) {
  // 12 s at 50 Hz: frames 0..600.
  WindowFrames f = WindowFrameRange(601, 50, 5, 1, 0);
  EXPECT_EQ(f.first, 0);
  EXPECT_EQ(f.rollout_start, 0);  // the ramp start is clamped at the clip's start
  EXPECT_EQ(f.end, 250);
  EXPECT_EQ(f.steps(), 250);
  f = WindowFrameRange(601, 50, 5, 1, 1);
  EXPECT_EQ(f.first, 250);
  EXPECT_EQ(f.rollout_start, 200);
  EXPECT_EQ(f.end, 500);
  EXPECT_EQ(f.steps(), 300);
  f = WindowFrameRange(601, 50, 5, 1, 2);  // the 2 s tail ends at the clip's last frame
  EXPECT_EQ(f.first, 500);
  EXPECT_EQ(f.rollout_start, 450);
  EXPECT_EQ(f.end, 600);
  f = WindowFrameRange(601, 50, 5, 0, 1);  // no ramp
  EXPECT_EQ(f.rollout_start, 250);
  f = WindowFrameRange(601, 50, 2.5, 0.5, 3);
  EXPECT_EQ(f.first, 375);
  EXPECT_EQ(f.rollout_start, 350);
  EXPECT_EQ(f.end, 500);
}

TEST(WindowSplit, WindowsCoverTheFramesThePayloadModelAssignsThem) {
  // Training's PayloadModel puts clip time t in window floor(t / T_w); every
  // step from frame f (f < last) carries the load of f's window.
  for (int frames : {251, 252, 501, 601, 777}) {
    const int windows = NumWindows((frames - 1) / 50.0, 5.0);
    std::vector<int> owner(frames - 1, -1);
    for (int w = 0; w < windows; ++w) {
      const WindowFrames f = WindowFrameRange(frames, 50, 5, 1, w);
      for (int i = f.first; i < f.end; ++i) {
        ASSERT_EQ(owner[i], -1) << "windows overlap at frame " << i;
        owner[i] = w;
      }
    }
    for (int i = 0; i < frames - 1; ++i) {
      EXPECT_EQ(owner[i], static_cast<int>(std::floor((i / 50.0) / 5.0))) << frames << " frames, frame " << i;
    }
  }
}

TEST(WindowSplit, RejectsWindowsOutOfRangeAndOffTheFrameGrid) {
  EXPECT_EQ(ErrorOf([] { WindowFrameRange(601, 50, 5, 1, 3); }),
            "window 3: out of range: a clip of 601 frames has 3 windows of 5 s");
  EXPECT_NE(ErrorOf([] { WindowFrameRange(601, 50, 5, 1, -1); }).find("window -1: out of range"), std::string::npos);
  EXPECT_NE(ErrorOf([] { WindowFrameRange(601, 50, 5.01, 1, 0); }).find("window_s 5.01 s"), std::string::npos);
  EXPECT_NE(ErrorOf([] { WindowFrameRange(601, 50, 5, 0.015, 0); }).find("ramp_s 0.015 s"), std::string::npos);
}

// ---- The labeling env ----

TEST(LabelingEnv, TurnsObservationNoiseRandomizationAndPushesOff) {
  auto expert = testing::TestExpertEnvConfig();
  expert.mutable_termination()->set_root_xy_error_m(0.5);  // a CPU training aid
  ASSERT_TRUE(expert.observation_noise().enabled());
  ASSERT_TRUE(expert.randomization().enabled());
  SearchSettings s = testing::TestSettings();
  s.ramp_s = 0.5;
  const auto c = LabelingEnvConfig(expert, s, 7, 2);
  // Algorithm 1's "no termination" is the paper's: no horizontal term.
  EXPECT_EQ(c.termination().root_xy_error_m(), 0.0);
  EXPECT_FALSE(c.observation_noise().enabled());
  EXPECT_FALSE(c.randomization().enabled());
  EXPECT_EQ(c.randomization().push_max_linear_mps(), 0.0);
  EXPECT_EQ(c.randomization().push_max_angular_rps(), 0.0);
  EXPECT_TRUE(c.payload().enabled());
  EXPECT_EQ(c.payload().split_min(), 0.5);
  EXPECT_EQ(c.payload().split_max(), 0.5);
  EXPECT_EQ(c.payload().cone_deg(), 0.0);
  EXPECT_EQ(c.payload().transition_s(), 0.0);
  EXPECT_EQ(c.payload().start_ramp_s(), 0.5);
  EXPECT_FALSE(c.payload().has_caps_file());
  EXPECT_GE(c.termination().max_episode_s(), 1e5);
  EXPECT_EQ(c.num_envs(), 7);
  EXPECT_EQ(c.num_threads(), 2);
  // What the expert was trained with is kept.
  EXPECT_EQ(c.pd().gain_set(), config::PdConfig::STANDBY);
  EXPECT_EQ(c.termination().gravity_error(), expert.termination().gravity_error());
  EXPECT_EQ(c.observation().SerializeAsString(), expert.observation().SerializeAsString());
}

TEST(LabelingEnv, TheLabelerRollsOutOnTheCleanStreamWithNoiseAndRandomizationOff) {
  auto robot = testing::LoadRobot("g1");
  auto clean = std::make_shared<Clip>(MakeStandingClip(*robot, 6.0));
  auto raw = std::make_shared<Clip>(*clean);
  for (double& q : raw->joint_pos) q += 0.05;
  auto motions = std::make_shared<MotionSet>();
  motions->AddPair(clean, raw);
  WindowLabeler labeler(testing::TestExpertEnvConfig(), robot, motions, std::make_shared<HoldPoseExpert>(),
                        testing::TestSettings());
  EXPECT_FALSE(labeler.env_config().observation_noise().enabled());
  EXPECT_FALSE(labeler.env_config().randomization().enabled());
  ASSERT_EQ(labeler.rollout_motions().size(), 1u);
  EXPECT_EQ(labeler.rollout_motions()[0].clean, clean);
  EXPECT_EQ(labeler.rollout_motions()[0].raw, clean);
  EXPECT_EQ(labeler.motion_name(0), "standing");
  EXPECT_EQ(labeler.FindMotion("standing"), 0);
  EXPECT_EQ(labeler.FindMotion("walk"), -1);
  EXPECT_EQ(labeler.num_windows(0), 2);
  EXPECT_EQ(labeler.total_windows(), 2);
  const WindowFrames f = labeler.frames(0, 1);
  EXPECT_EQ(f.rollout_start, 200);
  EXPECT_EQ(f.end, 300);
}

// ---- Algorithm 1 ----

struct Labeled {
  std::shared_ptr<const RobotModel> robot;
  std::shared_ptr<MotionSet> motions;
  // [motion][window], the whole grid in one round, on 2 threads.
  std::vector<std::vector<WindowResult>> batched;
};

std::unique_ptr<WindowLabeler> MakeLabeler(const Labeled& l, SearchSettings::Method method, int threads, int per_round) {
  SearchSettings s = testing::TestSettings();
  s.method = method;
  return std::make_unique<WindowLabeler>(testing::TestExpertEnvConfig(), l.robot, l.motions,
                                         std::make_shared<ReferencePoseExpert>(), s, LabelerOptions{threads, per_round, {}});
}

// The test motions labeled once for the whole binary.
const Labeled& TestLabels() {
  static const Labeled labeled = [] {
    Labeled l;
    l.robot = testing::LoadRobot("g1");
    l.motions = testing::TestMotions(*l.robot);
    auto labeler = MakeLabeler(l, SearchSettings::Method::kLinear, 2, 7);
    for (int m = 0; m < labeler->num_motions(); ++m) {
      l.batched.emplace_back();
      for (int w = 0; w < labeler->num_windows(m); ++w) l.batched.back().push_back(labeler->Label(m, w));
    }
    return l;
  }();
  return labeled;
}

int FirstSurvivor(const WindowResult& r) {
  for (size_t j = 0; j < r.survived.size(); ++j) {
    if (r.survived[j] == 1) return static_cast<int>(j);
  }
  return -1;
}

TEST(WindowLabeler, SplitsTheTestMotionsIntoTheirWindows) {
  const Labeled& l = TestLabels();
  ASSERT_EQ(l.batched.size(), 2u);
  EXPECT_EQ(l.batched[0].size(), 3u);  // standing 12 s
  EXPECT_EQ(l.batched[1].size(), 4u);  // reach 20 s
}

TEST(WindowLabeler, SameInputsGiveBitIdenticalLabelsOnAnyThreadCount) {
  const Labeled& l = TestLabels();
  auto one_thread = MakeLabeler(l, SearchSettings::Method::kLinear, 1, 7);
  for (int m = 0; m < one_thread->num_motions(); ++m) {
    for (int w = 0; w < one_thread->num_windows(m); ++w) {
      const WindowResult r = one_thread->Label(m, w);
      EXPECT_EQ(r.cap_kg, l.batched[m][w].cap_kg) << m << "/" << w;
      EXPECT_EQ(r.survived, l.batched[m][w].survived) << m << "/" << w;
      EXPECT_EQ(r.steps_simulated, l.batched[m][w].steps_simulated) << m << "/" << w;
    }
  }
  // And the same labeler asked again, after other windows ran in its envs.
  auto again = MakeLabeler(l, SearchSettings::Method::kLinear, 2, 100);
  EXPECT_EQ(again->Label(1, 2).survived, l.batched[1][2].survived);
  EXPECT_EQ(again->Label(1, 0).survived, l.batched[1][0].survived);
}

// A farm worker moves from clip to clip in one rollout env: the labels are
// those of a labeler built for the clip, and a bad set leaves the old one.
TEST(WindowLabeler, ReplacingTheMotionsKeepsTheLabels) {
  const Labeled& l = TestLabels();
  auto one = std::make_shared<MotionSet>();
  one->Add(l.motions->motions()[0].clean);
  SearchSettings s = testing::TestSettings();
  // The whole grid per round, as TestLabels: the same rollouts, step for step.
  WindowLabeler labeler(testing::TestExpertEnvConfig(), l.robot, one, std::make_shared<ReferencePoseExpert>(), s,
                        LabelerOptions{1, 7, {}});
  EXPECT_EQ(labeler.Label(0, 1).cap_kg, l.batched[0][1].cap_kg);
  auto reach = std::make_shared<MotionSet>();
  reach->Add(l.motions->motions()[1].clean);
  labeler.ReplaceMotions(reach);
  ASSERT_EQ(labeler.num_motions(), 1);
  EXPECT_EQ(labeler.motion_name(0), "reach");
  ASSERT_EQ(labeler.num_windows(0), 4);
  for (int w = 0; w < 4; ++w) {
    const WindowResult r = labeler.Label(0, w);
    EXPECT_EQ(r.cap_kg, l.batched[1][w].cap_kg) << w;
    EXPECT_EQ(r.rollouts, l.batched[1][w].rollouts) << w;
    EXPECT_EQ(r.survived, l.batched[1][w].survived) << w;
    EXPECT_EQ(r.steps_simulated, l.batched[1][w].steps_simulated) << w;
  }
  auto twice = std::make_shared<MotionSet>();
  twice->Add(l.motions->motions()[0].clean);
  twice->Add(l.motions->motions()[0].clean);
  EXPECT_NE(ErrorOf([&] { labeler.ReplaceMotions(twice); }).find("appears twice"), std::string::npos);
  EXPECT_EQ(labeler.motion_name(0), "reach");
  EXPECT_EQ(labeler.Label(0, 3).cap_kg, l.batched[1][3].cap_kg);
}

TEST(WindowLabeler, StopsAtFirstLoadThatCompletes) {
  const Labeled& l = TestLabels();
  auto labeler = MakeLabeler(l, SearchSettings::Method::kLinear, 2, 1);
  const auto& grid = labeler->settings().grid_kg;
  for (int m = 0; m < labeler->num_motions(); ++m) {
    for (int w = 0; w < labeler->num_windows(m); ++w) {
      const WindowResult r = labeler->Label(m, w);
      const int first = FirstSurvivor(r);
      if (first < 0) {
        EXPECT_EQ(r.cap_kg, 0.0);
        EXPECT_EQ(r.rollouts, 7);
      } else {
        EXPECT_EQ(r.cap_kg, grid[first]);
        EXPECT_EQ(r.rollouts, first + 1);
        for (int j = first + 1; j < 7; ++j) EXPECT_EQ(r.survived[j], -1) << "candidate " << j << " ran";
      }
      for (int j = 0; j < (first < 0 ? 7 : first); ++j) EXPECT_EQ(r.survived[j], 0);
      EXPECT_EQ(r.rollouts_simulated, r.rollouts);
      // One at a time, Algorithm 1 simulates what it counts; the batched
      // search simulates the whole grid and counts the same.
      EXPECT_EQ(r.cap_kg, l.batched[m][w].cap_kg);
      EXPECT_EQ(r.rollouts, l.batched[m][w].rollouts);
      EXPECT_EQ(l.batched[m][w].rollouts_simulated, 7);
    }
  }
}

TEST(WindowLabeler, RoundsOfAnySizeGiveTheSameLabels) {
  const Labeled& l = TestLabels();
  // Rounds of 3, and the default: one candidate per thread (2).
  for (const auto& [per_round, size] : {std::pair{3, 3}, std::pair{0, 2}}) {
    auto labeler = MakeLabeler(l, SearchSettings::Method::kLinear, 2, per_round);
    for (int m = 0; m < labeler->num_motions(); ++m) {
      for (int w = 0; w < labeler->num_windows(m); ++w) {
        const WindowResult r = labeler->Label(m, w);
        EXPECT_EQ(r.cap_kg, l.batched[m][w].cap_kg) << m << "/" << w;
        EXPECT_EQ(r.rollouts, l.batched[m][w].rollouts) << m << "/" << w;
        // Candidates up to the end of the round with the survivor.
        const int first = FirstSurvivor(r);
        EXPECT_EQ(r.rollouts_simulated, first < 0 ? 7 : std::min(7, (first / size + 1) * size)) << m << "/" << w;
      }
    }
  }
}

// One rollout of `load_kg` in a VectorEnv configured by hand (not by the
// labeler): the definition of "the expert survives the window".
bool SurvivesIndependently(const Labeled& l, int motion, int first_frame, int end_frame, double load_kg) {
  auto c = testing::TestExpertEnvConfig();
  c.set_num_envs(1);
  c.set_num_threads(1);
  c.mutable_observation_noise()->set_enabled(false);
  c.mutable_randomization()->set_enabled(false);
  c.mutable_termination()->set_max_episode_s(1000);
  auto* p = c.mutable_payload();
  p->set_enabled(load_kg > 0);
  p->set_fixed_load_kg(load_kg);
  p->set_split_min(0.5);
  p->set_split_max(0.5);
  p->set_cone_deg(0);
  p->set_start_ramp_s(1.0);
  VectorEnv env(c, l.robot, l.motions);
  ReferencePoseExpert expert;
  std::vector<float> actions(l.robot->num_joints());
  const int start = std::max(0, first_frame - 50);
  env.ResetEnv(0, motion, start);
  for (int f = start; f < end_frame; ++f) {
    expert.Act(env, actions.data());
    env.Step(actions.data());
    if (env.terminated()[0]) return false;
  }
  return true;
}

TEST(WindowLabeler, CapIsTheHighestLoadAnIndependentRolloutSurvives) {
  const Labeled& l = TestLabels();
  const auto grid = testing::TestSettings().grid_kg;
  // The reach clip: 20 s, windows [0, 250), [250, 500), [500, 750), [750, 1000].
  const int motion = 1;
  for (int w = 0; w < 4; ++w) {
    const WindowResult& r = l.batched[motion][w];
    double highest = 0;
    for (size_t j = 0; j < grid.size(); ++j) {
      const bool survived = SurvivesIndependently(l, motion, 250 * w, 250 * (w + 1), grid[j]);
      EXPECT_EQ(r.survived[j], survived ? 1 : 0) << "window " << w << ", " << grid[j] << " kg";
      if (survived) highest = std::max(highest, grid[j]);
    }
    EXPECT_EQ(r.cap_kg, highest) << "window " << w;
  }
}

TEST(WindowLabeler, BisectionMatchesLinearWithFewerRolloutsWhereFeasibilityIsMonotone) {
  const Labeled& l = TestLabels();
  auto bisection = MakeLabeler(l, SearchSettings::Method::kBisection, 2, 0);
  int linear_rollouts = 0, bisection_rollouts = 0;
  for (int m = 0; m < bisection->num_motions(); ++m) {
    for (int w = 0; w < bisection->num_windows(m); ++w) {
      const WindowResult& linear = l.batched[m][w];
      // The premise: survivors form a suffix of the descending grid.
      for (size_t j = 1; j < linear.survived.size(); ++j) {
        ASSERT_GE(linear.survived[j], linear.survived[j - 1]) << m << "/" << w << ": feasibility is not monotone";
      }
      const WindowResult r = bisection->Label(m, w);
      EXPECT_EQ(r.cap_kg, linear.cap_kg) << m << "/" << w;
      EXPECT_LE(r.rollouts, 3) << m << "/" << w;  // ceil(log2(7 + 1))
      EXPECT_EQ(r.rollouts, r.rollouts_simulated);
      for (size_t j = 0; j < r.survived.size(); ++j) {
        if (r.survived[j] >= 0) {
          EXPECT_EQ(r.survived[j], linear.survived[j]) << m << "/" << w << " candidate " << j;
        }
      }
      linear_rollouts += linear.rollouts;
      bisection_rollouts += r.rollouts;
    }
  }
  EXPECT_LT(bisection_rollouts, linear_rollouts);
}

TEST(WindowLabeler, AWindowTheExpertSurvivesAtNoLoadGetsZero) {
  const Labeled& l = TestLabels();
  // Reach window 3: arms straight forward; the robot falls unloaded.
  const WindowResult& r = l.batched[1][3];
  EXPECT_EQ(r.cap_kg, 0.0);
  EXPECT_EQ(r.survived, std::vector<int8_t>(7, 0));
  EXPECT_EQ(r.rollouts, 7);
}

TEST(WindowLabeler, CapsFollowWhatEachWindowAsksOfTheRobot) {
  const Labeled& l = TestLabels();
  const auto& standing = l.batched[0];
  const auto& reach = l.batched[1];
  // Arms slightly forward from the start: the grid's top survives, found
  // by Algorithm 1's first rollout.
  EXPECT_EQ(reach[0].cap_kg, 12.0);
  EXPECT_EQ(reach[0].rollouts, 1);
  // Half forward carries less than standing; straight forward nothing.
  EXPECT_GT(reach[2].cap_kg, 0.0);
  EXPECT_LT(reach[2].cap_kg, standing[0].cap_kg);
  EXPECT_EQ(reach[3].cap_kg, 0.0);
  std::set<double> distinct;
  for (const auto& r : reach) distinct.insert(r.cap_kg);
  EXPECT_EQ(distinct.size(), 4u);
}

TEST(WindowLabeler, ReachingTheClipsEndIsATimeOutNotAFailure) {
  const Labeled& l = TestLabels();
  // Standing window 2 runs to the clip's last frame, where the env times out.
  const WindowResult& r = l.batched[0][2];
  EXPECT_EQ(r.survived.back(), 1);
  EXPECT_GT(r.cap_kg, 0.0);
  EXPECT_EQ(r.cap_kg, l.batched[0][1].cap_kg);
}

TEST(WindowLabeler, RejectsOutOfRangeWindowsAndDuplicateMotions) {
  const Labeled& l = TestLabels();
  auto labeler = MakeLabeler(l, SearchSettings::Method::kLinear, 1, 0);
  EXPECT_EQ(ErrorOf([&] { labeler->Label(0, 3); }),
            "labeler: motion 'standing' window 3: out of range: the motion has 3 windows of 5 s");
  EXPECT_EQ(ErrorOf([&] { labeler->Label(2, 0); }), "labeler: motion 2: out of range: the motion set has 2 motions");
  auto twice = std::make_shared<MotionSet>();
  twice->Add((*l.motions)[0].clean);
  twice->Add((*l.motions)[0].clean);
  EXPECT_EQ(ErrorOf([&] {
              WindowLabeler(testing::TestExpertEnvConfig(), l.robot, twice, std::make_shared<HoldPoseExpert>(),
                            testing::TestSettings());
            }),
            "labeler: motion 'standing' appears twice in the motion set; caps are keyed by motion name");
  SearchSettings bad = testing::TestSettings();
  bad.window_s = 4.99;
  EXPECT_NE(ErrorOf([&] {
              WindowLabeler(testing::TestExpertEnvConfig(), l.robot, l.motions, std::make_shared<HoldPoseExpert>(), bad);
            }).find("field window_s: value 4.99"),
            std::string::npos);
}

TEST(LabelAllInProcess, LabelsEveryWindowAndRecordsTheSettings) {
  const Labeled& l = TestLabels();
  auto labeler = MakeLabeler(l, SearchSettings::Method::kLinear, 2, 7);
  LabelStats stats;
  int calls = 0;
  const config::PayloadCapsFile file =
      LabelAllInProcess(*labeler, "builtin:reference_pose", &stats, [&](int, int, const WindowResult&) { ++calls; });
  EXPECT_EQ(file.format_version(), 1);
  EXPECT_EQ(file.robot(), "g1");
  EXPECT_EQ(file.window_s(), 5.0);
  EXPECT_EQ(file.ramp_s(), 1.0);
  EXPECT_EQ(file.load_grid(), "12:0:2");
  EXPECT_EQ(file.expert_checkpoint(), "builtin:reference_pose");
  ASSERT_EQ(file.motions_size(), 2);
  int64_t rollouts = 0, steps = 0;
  for (int m = 0; m < 2; ++m) {
    EXPECT_EQ(file.motions(m).motion(), labeler->motion_name(m));
    ASSERT_EQ(file.motions(m).cap_kg_size(), static_cast<int>(l.batched[m].size()));
    for (int w = 0; w < file.motions(m).cap_kg_size(); ++w) {
      EXPECT_EQ(file.motions(m).cap_kg(w), l.batched[m][w].cap_kg);
      rollouts += l.batched[m][w].rollouts;
      steps += l.batched[m][w].steps_simulated;
    }
  }
  EXPECT_EQ(calls, 7);
  EXPECT_EQ(stats.windows, 7);
  EXPECT_EQ(stats.rollouts, rollouts);
  EXPECT_EQ(stats.rollouts_simulated, 49);
  EXPECT_EQ(stats.steps_simulated, steps);
  EXPECT_GT(stats.seconds, 0.0);
}

}  // namespace
}  // namespace heft
