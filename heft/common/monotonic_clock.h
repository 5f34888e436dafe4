// The monotonic clock (CLOCK_MONOTONIC, as std::chrono::steady_clock on
// Linux) that heft's real-time loops time themselves and sleep on: the
// teleop gateway, the simulated robot and the VR replay.
#pragma once

#include <errno.h>
#include <time.h>

#include <cstdint>

namespace heft {

inline int64_t MonotonicNowNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

inline int64_t MonotonicNowUs() { return MonotonicNowNs() / 1000; }

// Sleeps until the monotonic clock reads `t_ns` (absolute; resumes after a
// signal; returns at once for a time already past).
inline void SleepUntilMonotonicNs(int64_t t_ns) {
  timespec ts{};
  ts.tv_sec = t_ns / 1000000000;
  ts.tv_nsec = t_ns % 1000000000;
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

}  // namespace heft
