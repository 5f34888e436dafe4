// `heft chaos`: service soaks under seeded faults (heft/chaos).
#pragma once

#include <cstdint>
#include <string>

namespace heft::cli {

struct ChaosOptions {
  std::string what = "labeler";  // labeler, cluster, or all (both at once)
  double minutes = 2;
  uint64_t seed = 1;
  std::string dir;  // empty: runs/chaos/<what>-<seed>-<time>
  int workers = 2;
  int domain = 90;  // the labeler's; the cluster's (all: + 10) and its data domain + 1
  int iterations = 0;  // the cluster learner's budget in 64-frame updates (0: 300 per minute)
  // The cluster soak's full-disk faults (ClusterChaosOptions::disk_full): the
  // command re-executes itself in a mount namespace of its own (argc/argv,
  // as root) and leaves them out, saying why, where it cannot.
  bool disk_full = true;
  int argc = 0;
  char** argv = nullptr;
};
int ChaosCommand(const ChaosOptions& options);

}  // namespace heft::cli
