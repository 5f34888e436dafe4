// A warning logged at most once a second, with the count of the ones
// folded into it: for a service that must log every rejected message
// without a flood of them drowning everything else (one instance per kind).
#pragma once

#include <cstdint>
#include <string>

#include "heft/common/logging.h"

namespace heft {

class RateLimitedLog {
 public:
  explicit RateLimitedLog(std::string logger) : logger_(std::move(logger)) {}

  // `now_ns`: a monotonic clock.
  void Log(const std::string& what, int64_t now_ns) {
    ++suppressed_;
    if (last_ns_ != 0 && now_ns - last_ns_ < 1000000000) return;
    GetLogger(logger_)->warn("{} ({} like this since the last report)", what, suppressed_);
    suppressed_ = 0;
    last_ns_ = now_ns;
  }

 private:
  std::string logger_;
  int64_t last_ns_ = 0;
  int64_t suppressed_ = 0;
};

}  // namespace heft
