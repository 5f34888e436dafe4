// CPU seconds (user + system, all threads) from getrusage: benchmarks and
// workers report CPU time beside wall time.
#pragma once

#include <sys/resource.h>

namespace heft {

// RUSAGE_SELF: this process so far; RUSAGE_CHILDREN: its reaped children.
inline double CpuSeconds(int who = RUSAGE_SELF) {
  rusage u{};
  getrusage(who, &u);
  return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

}  // namespace heft
