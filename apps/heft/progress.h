// A progress line for long CLI runs: "label i/N  r/s  ETA s", printed to
// stderr at most twice a second and once at the end.
#pragma once

#include <chrono>
#include <cstdio>
#include <string>

namespace heft::cli {

class Progress {
 public:
  Progress(std::string label, long long total) : label_(std::move(label)), total_(total) {}
  void Update(long long done) {
    if (finished_) return;
    if (done > total_) done = total_;
    const auto now = Clock::now();
    const double since = std::chrono::duration<double>(now - last_).count();
    if (done < total_ && since < 0.5) return;
    finished_ = done >= total_;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0.0;
    const double eta = rate > 0 ? (total_ - done) / rate : 0.0;
    std::fprintf(stderr, "\r%s %lld/%lld  %.1f/s  ETA %.0f s   ", label_.c_str(), done, total_, rate, eta);
    if (done >= total_) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::string label_;
  long long total_;
  bool finished_ = false;
  Clock::time_point start_ = Clock::now();
  Clock::time_point last_ = Clock::now() - std::chrono::seconds(1);
};

}  // namespace heft::cli
