// `heft cluster up|status`, `heft bench cluster` and its hidden helper
// `heft bench dds-peer`.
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

// One side of BenchCluster's transport loop (heft/transport/dds_benchmark.h),
// run by BenchCluster as a child process so that writer and reader talk
// across processes over lo, as services do. Prints its result as one line
// "dds_peer mode=... role=... samples=... bytes_per_second=...
// samples_per_second=... complete=0|1". Cyclone is configured from
// $CYCLONEDDS_URI, or from configs/dds/loopback.xml if that is unset.
struct BenchDdsPeerOptions {
  std::string mode = "raw";     // raw: the Cyclone C API; bus: heft's DDS Bus with TrajectoryQos()
  std::string role = "reader";  // reader or writer
  int domain_id = 59;
  double seconds = 3.0;  // the writer's write time (the reader's timeouts follow from it)
  size_t bytes = 0;      // writer: the sample size; reader: the size every sample must have (0: any)
  std::string topic = "heft_bench_blob";
};
int BenchDdsPeer(const BenchDdsPeerOptions& options);

}  // namespace heft::cli
