// `heft cluster up|status` and `heft bench cluster`.
#pragma once

#include <string>

namespace heft::cli {

struct ClusterUpOptions {
  std::string config = "configs/cluster/g1_local.textproto";
  int workers = -1;             // -1: the config's num_workers
  double status_every_s = 30;   // print the status table this often (0: never)
  bool restart_workers = true;  // restart a worker that dies
};
int ClusterUp(const ClusterUpOptions& options);

struct ClusterStatusOptions {
  std::string config = "configs/cluster/g1_local.textproto";
  double wait_s = 2.0;
};
int ClusterStatus(const ClusterStatusOptions& options);

struct BenchClusterOptions {
  std::string config = "configs/cluster/g1_local.textproto";
  int iterations = 8;
  double transport_seconds = 3.0;
  int domain_id = 57;  // domains of its own (this one and the next three), so a running cluster is not disturbed
};
int BenchCluster(const BenchClusterOptions& options);

}  // namespace heft::cli
