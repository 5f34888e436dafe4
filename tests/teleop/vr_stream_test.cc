// vr_frame_t from clips and lcm-logger replay, over memq:// (no network).
#include <atomic>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <lcm/lcm-cpp.hpp>

#include "heft/motion/builtin_clips.h"
#include "heft/teleop/vr_stream.h"
#include "heft/transport/lcm_endpoint.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

TEST(ClipVrFrame, TrackersAreTheClipsHeadHandsPelvisAndFeetPoses) {
  auto robot = RobotModel::Load(testing::RobotSpec("l7"));
  const Clip clip = MakeSquatSwayClip(*robot, 1.0);
  const VrTrackerMap map = MakeVrTrackerMap(*robot, clip);
  ASSERT_EQ(map.names, (std::vector<std::string>{"head", "left_hand", "right_hand", "pelvis", "left_foot",
                                                 "right_foot"}));
  const heft_lcm::vr_frame_t f = ClipVrFrame(clip, map, 10, 42, 1234);
  EXPECT_EQ(f.seq, 42);
  EXPECT_EQ(f.timestamp_us, 1234);
  EXPECT_EQ(f.source, heft_lcm::vr_frame_t::SOURCE_TRACKERS);
  EXPECT_EQ(ValidateVrFrame(f), "");
  const FrameView v = ClipFrame(clip, 10);
  const int head = static_cast<int>(std::find(clip.body_names.begin(), clip.body_names.end(), "head_mimic") -
                                    clip.body_names.begin());
  for (int a = 0; a < 3; ++a) {
    EXPECT_EQ(f.position[0][a], v.body_pos[3 * head + a]);
    EXPECT_EQ(f.position[3][a], v.root_pos[a]);
  }
  for (int a = 0; a < 4; ++a) EXPECT_EQ(f.orientation[3][a], v.root_quat[a]);
  const int left_foot = robot->foot_keypoints()[0];
  EXPECT_EQ(f.position[4][2], v.body_pos[3 * left_foot + 2]);
  EXPECT_EQ(MakeVrTrackerMap(*robot, clip, false).names.size(), 3u);
}

TEST(ClipVrFrame, MissingBodyNamesTheClipAndTracker) {
  auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  Clip clip = MakeStandingClip(*robot, 0.1);
  for (auto& name : clip.body_names) {
    if (name == "head_mimic") name = "renamed";
  }
  EXPECT_EQ(testing::ErrorOf([&] { MakeVrTrackerMap(*robot, clip); }),
            "clip 'standing': no body for VR tracker 'head' (looked for head_mimic)");
}

TEST(ReplayLcmLog, ReplaysTheChannelsFramesWithFreshTimestamps) {
  testing::TempDir dir;
  const std::string path = dir.File("vr.lcmlog");
  {
    lcm::LogFile log(path, "w");
    ASSERT_TRUE(log.good());
    auto write = [&](int64_t utime, const std::string& channel, const std::vector<uint8_t>& bytes) {
      lcm::LogEvent e;
      e.eventnum = 0;
      e.timestamp = utime;
      e.channel = channel;
      e.datalen = static_cast<int32_t>(bytes.size());
      e.data = const_cast<uint8_t*>(bytes.data());
      ASSERT_EQ(log.writeEvent(&e), 0);
    };
    for (int i = 0; i < 10; ++i) {
      heft_lcm::vr_frame_t f;
      f.timestamp_us = 1000 + i;
      f.seq = 100 + i;
      f.source = heft_lcm::vr_frame_t::SOURCE_TRACKERS;
      f.num_points = 1;
      f.names = {"head"};
      f.position = {{0, 0, 1.5 + 0.01 * i}};
      f.orientation = {{1, 0, 0, 0}};
      write(5000000 + 10000 * i, lcm_channels::kVrFrame, EncodeLcm(f));
      write(5000000 + 10000 * i + 1, "OTHER", {1, 2, 3});
    }
    write(5100000, lcm_channels::kVrFrame, {9, 9, 9});  // undecodable: skipped
  }
  LcmEndpoint ep("memq://");
  std::vector<heft_lcm::vr_frame_t> got;
  ep.Subscribe<heft_lcm::vr_frame_t>(lcm_channels::kVrFrame,
                                     [&](const std::string&, const heft_lcm::vr_frame_t& f) { got.push_back(f); });
  std::atomic<bool> stop{false};
  VrReplayOptions options;
  options.rate = 4.0;
  const int64_t before = RealtimeNowUs();
  const VrReplaySummary s = ReplayLcmLog(ep, path, options, stop);
  EXPECT_EQ(s.frames_sent, 10);
  EXPECT_EQ(s.skipped, 1);
  ep.HandleAvailable();
  ASSERT_EQ(got.size(), 10u);
  for (int i = 0; i < 10; ++i) {
    EXPECT_EQ(got[i].seq, 100 + i);
    EXPECT_GE(got[i].timestamp_us, before);
    EXPECT_DOUBLE_EQ(got[i].position[0][2], 1.5 + 0.01 * i);
  }
  EXPECT_NE(testing::ErrorOf([&] {
              VrReplayOptions other;
              other.channel = "NOPE";
              ReplayLcmLog(ep, path, other, stop);
            }).find("no vr_frame_t events on channel 'NOPE'"),
            std::string::npos);
}

TEST(ReplayClip, SendsEveryFrameWithIncreasingSeq) {
  auto robot = RobotModel::Load(testing::RobotSpec("g1"));
  const Clip clip = MakeStandingClip(*robot, 0.2);  // 11 frames
  LcmEndpoint ep("memq://");
  std::vector<int64_t> seqs;
  ep.Subscribe<heft_lcm::vr_frame_t>(lcm_channels::kVrFrame, [&](const std::string&, const heft_lcm::vr_frame_t& f) {
    seqs.push_back(f.seq);
  });
  std::atomic<bool> stop{false};
  VrReplayOptions options;
  options.rate = 10.0;
  const VrReplaySummary s = ReplayClip(ep, clip, MakeVrTrackerMap(*robot, clip), options, stop);
  EXPECT_EQ(s.frames_sent, clip.num_frames);
  ep.HandleAvailable();
  ASSERT_EQ(static_cast<int>(seqs.size()), clip.num_frames);
  for (int i = 0; i < clip.num_frames; ++i) EXPECT_EQ(seqs[i], i);
  options.rate = 0;
  EXPECT_EQ(testing::ErrorOf([&] { ReplayClip(ep, clip, MakeVrTrackerMap(*robot, clip), options, stop); }),
            "--rate = 0: expected in (0, 100]");
}

}  // namespace
}  // namespace heft
