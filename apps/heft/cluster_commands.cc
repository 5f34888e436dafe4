#include "apps/heft/cluster_commands.h"

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <thread>

#include "heft/cluster/cluster_config.h"
#include "heft/cluster/cluster_status.h"
#include "heft/cluster/local_cluster.h"
#include "heft/cluster/service_bus.h"
#include "heft/cluster/service_identity.h"
#include "heft/cluster/stop_signal.h"
#include "heft/cluster/trajectory_chunk.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/rl/trainer.h"
#include "heft/sim/observation_layout.h"
#include "heft/transport/dds_benchmark.h"
#include "heft/transport/dds_bus.h"
#include "heft/transport/topics.h"

namespace heft::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// Pins this process's Cyclone DDS like its services (environment first).
void PinDds(const cluster::LoadedClusterConfig& config) {
  const std::string uri = cluster::DdsUriFor(config);
  if (!uri.empty()) ::setenv("CYCLONEDDS_URI", uri.c_str(), 1);
}

std::string ResolveConfig(const std::string& path) {
  if (fs::exists(path)) return path;
  const std::string in_source = SourcePath(path);
  if (fs::exists(in_source)) return in_source;
  ThrowError("{}: no such cluster config", path);
}

std::map<std::string, double> ReadKeyValues(const std::string& path) {
  std::ifstream in(path);
  if (!in) ThrowError("{}: missing (did the learner finish?)", path);
  std::map<std::string, double> kv;
  std::string line;
  while (std::getline(in, line)) {
    const auto eq = line.find('=');
    if (eq != std::string::npos) kv[line.substr(0, eq)] = std::atof(line.substr(eq + 1).c_str());
  }
  return kv;
}

}  // namespace

int ClusterUp(const ClusterUpOptions& o) {
  const auto& stop = cluster::InstallStopSignals();
  cluster::LocalClusterOptions lo;
  lo.config_path = ResolveConfig(o.config);
  lo.num_workers = o.workers;
  cluster::LocalCluster local(lo);
  PinDds(local.config());
  std::printf("heft cluster: param_server, learner and %d rollout workers (%s); logs in %s\n", local.num_workers(),
              lo.config_path.c_str(), local.log_dir().c_str());
  local.StartAll();
  auto bus = cluster::MakeServiceBus(local.config().cluster, lo.config_path);
  auto last_status = Clock::now();
  std::vector<int> restarts(local.num_workers(), 0);
  int param_server_restarts = 0;
  int code = 0;
  while (true) {
    if (stop.load()) {
      std::printf("heft cluster: stopping\n");
      code = 130;
      break;
    }
    if (!local.learner().running()) {
      std::printf("heft cluster: learner %s\n", local.learner().Describe().c_str());
      code = local.learner().exit_code() == 0 ? 0 : 1;
      break;
    }
    if (!local.param_server().running()) {
      if (++param_server_restarts > 5) {
        std::printf("heft cluster: param_server %s again (log %s); giving up\n", local.param_server().Describe().c_str(),
                    local.param_server().log_path().c_str());
        code = 1;
        break;
      }
      std::printf("heft cluster: param_server %s; restarting it\n", local.param_server().Describe().c_str());
      local.StartParamServer();
    }
    for (int k = 0; k < local.num_workers(); ++k) {
      if (local.worker(k).running()) continue;
      std::printf("heft cluster: worker-%d %s (log %s)\n", k, local.worker(k).Describe().c_str(),
                  local.worker(k).log_path().c_str());
      if (o.restart_workers && restarts[k] < 5) {
        ++restarts[k];
        local.StartWorker(k);
      }
    }
    if (o.status_every_s > 0 &&
        std::chrono::duration<double>(Clock::now() - last_status).count() >= o.status_every_s) {
      last_status = Clock::now();
      std::printf("%s", cluster::FormatStatusTable(cluster::CollectHeartbeats(*bus, 0.5), cluster::WallTime()).c_str());
      std::fflush(stdout);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  local.StopAll(10.0);
  const std::string result = (fs::path(local.config().run_dir) / "learner_result.txt").string();
  if (fs::exists(result)) {
    std::ifstream in(result);
    std::printf("learner result (%s):\n%s", result.c_str(),
                std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>()).c_str());
  }
  return code;
}

int ClusterStatus(const ClusterStatusOptions& o) {
  const std::string path = ResolveConfig(o.config);
  const auto config = cluster::LoadClusterConfig(path);
  PinDds(config);
  auto bus = cluster::MakeServiceBus(config.cluster, path);
  const auto beats = cluster::CollectHeartbeats(*bus, o.wait_s);
  std::printf("%s", cluster::FormatStatusTable(beats, cluster::WallTime()).c_str());
  return 0;
}

int BenchCluster(const BenchClusterOptions& o) {
  const std::string path = ResolveConfig(o.config);
  const auto base = cluster::LoadClusterConfig(path);
  const int n = base.train.env_config().num_envs();
  if (n % 2 != 0) ThrowError("{}: bench cluster splits the train config's {} envs over 2 workers: use an even count", path, n);
  char tmpl[] = "/tmp/heft_bench_cluster_XXXXXX";
  if (::mkdtemp(tmpl) == nullptr) ThrowError("cannot make a temp dir");
  const fs::path dir = tmpl;
  std::printf("bench cluster: %s, %d envs x %d steps per update, %d iterations per run (temp %s)\n", path.c_str(), n,
              base.train.ppo().rollout_length(), o.iterations, dir.c_str());
  std::printf("machine: %u cores (check it is otherwise idle: other load skews every ratio)\n",
              std::thread::hardware_concurrency());

  // 1. `heft train`, in process, on the same config.
  double local_fps = 0;
  {
    config::TrainConfig tc = base.train;
    tc.set_max_iterations(o.iterations);
    tc.set_max_minutes(0);
    tc.set_max_frames(0);
    tc.set_checkpoint_every(0);
    tc.set_checkpoint_every_minutes(0);
    tc.set_log_every(0);
    tc.set_run_dir((dir / "local").string());
    std::vector<IterationReport> reports;
    Train(tc, nullptr, [&](const IterationReport& r) { reports.push_back(r); });
    if (reports.size() >= 2) {
      local_fps = (reports.back().frames - reports.front().frames) / (reports.back().seconds - reports.front().seconds);
    }
    std::printf("heft train:   %.0f frames/s (steady state, after the first iteration)\n", local_fps);
  }

  // 2. The cluster with 1 and 2 workers: the same batch per update.
  auto run_cluster = [&](int workers) {
    cluster::ClusterConfig cc = base.cluster;
    cc.set_train(fs::absolute(ResolveRelativeTo(path, base.cluster.train())).string());
    cc.set_num_workers(workers);
    cc.set_run_dir((dir / ("cluster" + std::to_string(workers))).string());
    cc.mutable_dds()->set_domain_id(o.domain_id);
    cc.mutable_dds()->clear_data_domain_id();
    if (!cc.dds().config_file().empty()) cc.mutable_dds()->set_config_file(fs::absolute(cc.dds().config_file()).string());
    cc.mutable_worker()->set_num_envs(n / workers);
    cc.mutable_worker()->set_num_threads(std::max(1, base.train.env_config().num_threads() / workers));
    cc.mutable_learner()->set_chunks_per_update(workers);
    cc.clear_train_overrides();
    for (const auto& ov : base.cluster.train_overrides()) cc.add_train_overrides(ov);
    cc.add_train_overrides("max_iterations=" + std::to_string(o.iterations + 1));  // +1: the first is warm-up
    cc.add_train_overrides("max_minutes=0");
    cc.add_train_overrides("max_frames=0");
    cc.add_train_overrides("log_every=0");
    const std::string cfg = (dir / ("cluster" + std::to_string(workers) + ".textproto")).string();
    WriteFileAtomically(cfg, TextProtoString(cc));
    cluster::LocalClusterOptions lo;
    lo.config_path = cfg;
    cluster::LocalCluster local(lo);
    local.StartAll();
    if (!local.learner().Wait(1800)) ThrowError("bench cluster: the {}-worker learner did not finish in 30 min", workers);
    local.StopAll(10.0);
    if (local.learner().exit_code() != 0) {
      ThrowError("bench cluster: learner {} (log {})", local.learner().Describe(), local.learner().log_path());
    }
    const auto kv = ReadKeyValues((fs::path(cc.run_dir()) / "learner_result.txt").string());
    const double fps = kv.at("steady_frames_per_second");
    std::printf("cluster x%d:   %.0f frames/s (ratio %.3f; chunks received %.0f, dropped for lag %.0f, rejected %.0f)\n",
                workers, fps, fps / std::max(1e-9, local_fps), kv.at("chunks_received"), kv.at("chunks_dropped_lag"),
                kv.at("chunks_rejected"));
    return fps;
  };
  PinDds(base);
  const double fps1 = run_cluster(1);
  const double fps2 = run_cluster(2);

  // 3. Transport: chunk-sized samples through heft's Bus vs a raw Cyclone loop.
  const auto& ec = base.train.env_config();
  auto robot = RobotModel::Load(ec.robot());
  const auto layouts = BuildObsLayouts(ec, robot->num_joints(), robot->num_keypoints());
  cluster::ChunkBuilder builder(
      cluster::MakeChunkSchema(ec, *robot, layouts, base.train.ppo().rollout_length(), n / 2));
  builder.Begin(base.train.phase() == config::TrainConfig::TEACHER);  // the wire form the workers send
  const size_t chunk_bytes = builder.chunk().ByteSizeLong();
  const auto raw = transport::RawDdsBlobLoop(o.domain_id + 2, chunk_bytes, o.transport_seconds);
  auto writer_bus = transport::MakeDdsBus(o.domain_id + 3);
  auto reader_bus = transport::MakeDdsBus(o.domain_id + 3);
  const auto bus = transport::BusBlobLoop(*writer_bus, *reader_bus, "heft_bench_blob", transport::TrajectoryQos(),
                                          chunk_bytes, o.transport_seconds);
  const double transport_ratio = bus.bytes_per_second / std::max(1e-9, raw.bytes_per_second);
  std::printf("transport:    %.1f MB samples: raw DDS %.0f MB/s, heft bus %.0f MB/s (ratio %.3f)\n", chunk_bytes / 1e6,
              raw.bytes_per_second / 1e6, bus.bytes_per_second / 1e6, transport_ratio);
  fs::remove_all(dir);
  std::printf("local_fps=%.0f cluster1_fps=%.0f cluster2_fps=%.0f ratio1=%.3f ratio2=%.3f chunk_mb=%.2f "
              "raw_dds_mbps=%.0f bus_mbps=%.0f transport_ratio=%.3f\n",
              local_fps, fps1, fps2, fps1 / std::max(1e-9, local_fps), fps2 / std::max(1e-9, local_fps),
              chunk_bytes / 1e6, raw.bytes_per_second / 1e6, bus.bytes_per_second / 1e6, transport_ratio);
  return 0;
}

}  // namespace heft::cli
