// VR streams over LCM: vr_frame_t from motion clips (the trackers a VR
// rig would report, from the clip's body poses), and `heft vr replay` of a
// clip or an lcm-logger log at its recorded rate.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

#include "heft/motion/clip.h"
#include "heft/robot/robot_model.h"
#include "heft/teleop/vr_trackers.h"
#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_messages.h"

namespace heft {

class LcmEndpoint;

// Which clip body each tracker reads (indices into clip.body_names; -1 =
// the clip's root, i.e. the pelvis).
struct VrTrackerMap {
  std::vector<std::string> names;
  std::vector<int> clip_body;
};

// VrTrackerRules on a clip's bodies. Throws heft::Error naming the clip and
// the missing body.
VrTrackerMap MakeVrTrackerMap(const RobotModel& robot, const Clip& clip, bool full = true);

// The vr_frame_t of clip frame `frame` (clamped): world positions and
// orientations (w x y z) of the mapped bodies, SOURCE_TRACKERS.
heft_lcm::vr_frame_t ClipVrFrame(const Clip& clip, const VrTrackerMap& trackers, int frame, int64_t seq,
                                 int64_t timestamp_us);

struct VrReplayOptions {
  std::string channel = lcm_channels::kVrFrame;
  // Playback speed (2 = twice the recorded rate).
  double rate = 1.0;
  bool loop = false;
};

struct VrReplaySummary {
  int64_t frames_sent = 0;
  int64_t skipped = 0;  // log events that did not decode as vr_frame_t
  double seconds = 0;
  double rate_hz = 0;
  std::string Describe() const;
};

// Sends every clip frame at clip.fps * rate, seq 0, 1, ... (continuing
// across loops), timestamp_us = now. Stops at the end (or, looping, when
// `stop` is set). Throws heft::Error on a bad rate.
VrReplaySummary ReplayClip(LcmEndpoint& lcm, const Clip& clip, const VrTrackerMap& trackers,
                           const VrReplayOptions& options, const std::atomic<bool>& stop);

// Replays the events of options.channel from an lcm-logger file with their
// recorded spacing / rate, timestamp_us rewritten to now (so receivers'
// staleness checks work) and, when looping, seq offset so it keeps
// increasing. Throws heft::Error naming the file if it cannot be read or has
// no event on the channel.
VrReplaySummary ReplayLcmLog(LcmEndpoint& lcm, const std::string& path, const VrReplayOptions& options,
                             const std::atomic<bool>& stop);

}  // namespace heft
