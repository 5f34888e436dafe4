// `heft chaos`: service soaks under seeded faults (heft/chaos).
#pragma once

#include <cstdint>
#include <string>

namespace heft::cli {

struct ChaosOptions {
  std::string what = "labeler";  // labeler (cluster and all: not built yet)
  double minutes = 2;
  uint64_t seed = 1;
  std::string dir;  // empty: runs/chaos/<what>-<seed>-<time>
  int workers = 2;
  int domain = 90;
};
int ChaosCommand(const ChaosOptions& options);

}  // namespace heft::cli
