#include "heft/teleop/vr_stream.h"

#include <algorithm>
#include <cmath>

#include <lcm/lcm-cpp.hpp>

#include "heft/common/error.h"
#include "heft/common/monotonic_clock.h"
#include "heft/transport/lcm_endpoint.h"

namespace heft {
namespace {

int BodyIndex(const Clip& clip, const std::string& name) {
  const auto it = std::find(clip.body_names.begin(), clip.body_names.end(), name);
  return it == clip.body_names.end() ? -2 : static_cast<int>(it - clip.body_names.begin());
}

void CheckRate(double rate) {
  if (!(rate > 0 && rate <= 100)) ThrowError("--rate = {}: expected in (0, 100]", rate);
}

VrReplaySummary Finish(VrReplaySummary s, int64_t start_us) {
  s.seconds = (MonotonicNowUs() - start_us) * 1e-6;
  // Frames per second over the spans between sends.
  s.rate_hz = s.frames_sent > 1 && s.seconds > 0 ? (s.frames_sent - 1) / s.seconds : 0;
  return s;
}

}  // namespace

VrTrackerMap MakeVrTrackerMap(const RobotModel& robot, const Clip& clip, bool full) {
  VrTrackerMap map;
  for (const VrTrackerRule& rule : VrTrackerRules(robot, full)) {
    int index = rule.bodies.empty() ? -1 : -2;
    for (const auto& body : rule.bodies) {
      if (index == -2) index = BodyIndex(clip, body);
    }
    if (index == -2) {
      ThrowError("clip '{}': no body for VR tracker '{}' (looked for {})", clip.name, rule.tracker,
                 fmt::join(rule.bodies, ", "));
    }
    map.names.push_back(rule.tracker);
    map.clip_body.push_back(index);
  }
  return map;
}

heft_lcm::vr_frame_t ClipVrFrame(const Clip& clip, const VrTrackerMap& trackers, int frame, int64_t seq,
                                 int64_t timestamp_us) {
  const FrameView f = ClipFrame(clip, frame);
  heft_lcm::vr_frame_t out;
  out.timestamp_us = timestamp_us;
  out.seq = seq;
  out.source = heft_lcm::vr_frame_t::SOURCE_TRACKERS;
  out.num_points = static_cast<int32_t>(trackers.names.size());
  out.names = trackers.names;
  out.position.resize(out.num_points);
  out.orientation.resize(out.num_points);
  for (int i = 0; i < out.num_points; ++i) {
    const int b = trackers.clip_body[i];
    const double* p = b < 0 ? f.root_pos : f.body_pos + 3 * b;
    const double* q = b < 0 ? f.root_quat : f.body_quat + 4 * b;
    out.position[i].assign(p, p + 3);
    out.orientation[i].assign(q, q + 4);
  }
  return out;
}

std::string VrReplaySummary::Describe() const {
  return fmt::format("frames_sent={} skipped={} seconds={:.3f} rate_hz={:.2f}", frames_sent, skipped, seconds,
                     rate_hz);
}

VrReplaySummary ReplayClip(LcmEndpoint& lcm, const Clip& clip, const VrTrackerMap& trackers,
                           const VrReplayOptions& options, const std::atomic<bool>& stop) {
  CheckRate(options.rate);
  if (clip.num_frames < 1) ThrowError("clip '{}': no frames", clip.name);
  const double period_us = 1e6 / (clip.fps * options.rate);
  VrReplaySummary s;
  const int64_t start = MonotonicNowUs();
  for (int64_t k = 0; !stop.load(); ++k) {
    if (!options.loop && k >= clip.num_frames) break;
    SleepUntilMonotonicNs(1000 * (start + static_cast<int64_t>(std::llround(k * period_us))));
    const int frame = static_cast<int>(k % clip.num_frames);
    if (lcm.Publish(options.channel, ClipVrFrame(clip, trackers, frame, k, RealtimeNowUs()))) ++s.frames_sent;
  }
  return Finish(s, start);
}

VrReplaySummary ReplayLcmLog(LcmEndpoint& lcm, const std::string& path, const VrReplayOptions& options,
                             const std::atomic<bool>& stop) {
  CheckRate(options.rate);
  // Read the channel's events once (VR logs are small: 90 Hz x 200 B).
  struct Event {
    int64_t utime;
    heft_lcm::vr_frame_t frame;
  };
  std::vector<Event> events;
  VrReplaySummary s;
  {
    lcm::LogFile log(path, "r");
    if (!log.good()) ThrowError("{}: cannot open as an LCM log", path);
    while (const lcm::LogEvent* e = log.readNextEvent()) {
      if (e->channel != options.channel) continue;
      Event ev;
      ev.utime = e->timestamp;
      if (!DecodeLcm(e->data, static_cast<size_t>(e->datalen), &ev.frame)) {
        ++s.skipped;
        continue;
      }
      events.push_back(std::move(ev));
    }
  }
  if (events.empty()) ThrowError("{}: no vr_frame_t events on channel '{}'", path, options.channel);
  const int64_t first_utime = events.front().utime;
  const int64_t span_us = events.back().utime - first_utime;
  const int64_t seq_span = events.back().frame.seq - events.front().frame.seq + 1;
  // One loop lasts the log's span plus one mean frame gap.
  const int64_t loop_us =
      span_us + (events.size() > 1 ? span_us / static_cast<int64_t>(events.size() - 1) : 20000);
  const int64_t start = MonotonicNowUs();
  for (int64_t pass = 0; !stop.load() && (pass == 0 || options.loop); ++pass) {
    for (size_t i = 0; i < events.size() && !stop.load(); ++i) {
      const double t_us = (pass * loop_us + (events[i].utime - first_utime)) / options.rate;
      SleepUntilMonotonicNs(1000 * (start + static_cast<int64_t>(std::llround(t_us))));
      heft_lcm::vr_frame_t frame = events[i].frame;
      frame.timestamp_us = RealtimeNowUs();
      frame.seq += pass * std::max<int64_t>(seq_span, 1);
      if (lcm.Publish(options.channel, frame)) ++s.frames_sent;
    }
  }
  return Finish(s, start);
}

}  // namespace heft
