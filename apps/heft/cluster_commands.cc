#include "apps/heft/cluster_commands.h"

#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <thread>
#include <vector>

#include "heft/cluster/cluster_config.h"
#include "heft/cluster/cluster_status.h"
#include "heft/cluster/local_cluster.h"
#include "heft/cluster/process.h"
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

// The line BenchDdsPeer prints as its result and CrossProcessLoop reads.
constexpr char kPeerLinePrefix[] = "dds_peer ";

std::string PeerLine(const std::string& mode, const std::string& role, const transport::ThroughputResult& r) {
  return fmt::format("{}mode={} role={} samples={} bytes_per_second={:.0f} samples_per_second={:.3f} complete={}",
                     kPeerLinePrefix, mode, role, r.samples, r.bytes_per_second, r.samples_per_second,
                     r.complete ? 1 : 0);
}

// The last result line in a dds-peer log (it may also hold Cyclone's or
// spdlog's messages).
transport::ThroughputResult ReadPeerLine(const std::string& log_path) {
  std::ifstream in(log_path);
  std::string line, found;
  while (std::getline(in, line)) {
    if (line.rfind(kPeerLinePrefix, 0) == 0) found = line;
  }
  if (found.empty()) ThrowError("{}: no '{}' result line", log_path, kPeerLinePrefix);
  std::map<std::string, std::string> kv;
  std::istringstream items(found.substr(sizeof(kPeerLinePrefix) - 1));
  std::string item;
  while (items >> item) {
    const auto eq = item.find('=');
    if (eq != std::string::npos) kv[item.substr(0, eq)] = item.substr(eq + 1);
  }
  try {
    transport::ThroughputResult r;
    r.samples = std::stoll(kv.at("samples"));
    r.bytes_per_second = std::stod(kv.at("bytes_per_second"));
    r.samples_per_second = std::stod(kv.at("samples_per_second"));
    r.complete = kv.at("complete") == "1";
    return r;
  } catch (const std::exception&) {
    ThrowError("{}: malformed result line '{}'", log_path, found);
  }
}

// The writer side of `mode` in this process (mode: raw or bus).
transport::ThroughputResult RunBlobWriter(const std::string& mode, int domain_id, const std::string& topic,
                                          size_t bytes, double seconds) {
  if (mode == "raw") return transport::RawDdsBlobWriter(domain_id, topic, bytes, seconds);
  auto bus = transport::MakeDdsBus(domain_id);
  return transport::BusBlobWriter(*bus, topic, transport::TrajectoryQos(), bytes, seconds);
}

// One transport loop across processes, the path a worker's chunks take: the
// reader in a `heft bench dds-peer` child (this binary again), the writer
// here. Returns the reader's result; its log goes to `log_dir`.
transport::ThroughputResult CrossProcessLoop(const std::string& mode, int domain_id, size_t bytes, double seconds,
                                             const fs::path& log_dir) {
  // Per process: two benchmarks on one domain must not feed each other.
  const std::string topic = fmt::format("heft_bench_{}_blob_{}", mode, ::getpid());
  const std::string log = (log_dir / ("dds_peer_" + mode + ".log")).string();
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  const std::string binary = ec ? cluster::ServiceBinary("heft") : self.string();
  std::vector<std::string> env;
  if (const char* uri = std::getenv("CYCLONEDDS_URI"); uri != nullptr) {
    env.push_back(std::string("CYCLONEDDS_URI=") + uri);
  }
  const std::vector<std::string> argv = {
      binary, "bench", "dds-peer", "--mode", mode, "--role", "reader", "--domain", std::to_string(domain_id),
      "--seconds", fmt::format("{}", seconds), "--bytes", std::to_string(bytes), "--topic", topic};
  auto child = cluster::ChildProcess::Spawn(argv, log, env);
  transport::ThroughputResult written;
  try {
    written = RunBlobWriter(mode, domain_id, topic, bytes, seconds);
  } catch (const Error& e) {
    child.running();  // reaps it if it died: Describe then says how
    ThrowError("bench cluster: {} transport writer: {} (reader {}, log {})", mode, e.what(), child.Describe(), log);
  }
  // The reader exits once it took the end marker; on its own timeouts at
  // worst (dds_benchmark.h), which this bound covers.
  if (!child.Wait(seconds + 25)) {
    child.Stop(1.0);
    ThrowError("bench cluster: {} transport reader did not finish (log {})", mode, log);
  }
  if (child.exit_code() != 0) ThrowError("bench cluster: {} transport reader {} (log {})", mode, child.Describe(), log);
  const auto read = ReadPeerLine(log);
  if (!read.complete || !written.complete || read.samples != written.samples) {
    std::printf("warning: %s transport loop incomplete: writer accepted %lld samples (complete %d), reader took %lld "
                "(complete %d); log %s\n",
                mode.c_str(), static_cast<long long>(written.samples), written.complete ? 1 : 0,
                static_cast<long long>(read.samples), read.complete ? 1 : 0, log.c_str());
  }
  return read;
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
  // Writer here, reader in a child process: in one process Cyclone would
  // hand samples over without UDP, which is not the path workers use.
  // Domains of their own, so the two runs cannot see each other.
  const auto raw = CrossProcessLoop("raw", o.domain_id + 2, chunk_bytes, o.transport_seconds, dir);
  const auto bus = CrossProcessLoop("bus", o.domain_id + 3, chunk_bytes, o.transport_seconds, dir);
  const double transport_ratio = bus.bytes_per_second / std::max(1e-9, raw.bytes_per_second);
  std::printf("transport:    %.1f MB samples, writer and reader in two processes over lo: raw DDS %.0f MB/s (%lld "
              "samples), heft bus %.0f MB/s (%lld samples) (ratio %.3f)\n",
              chunk_bytes / 1e6, raw.bytes_per_second / 1e6, static_cast<long long>(raw.samples),
              bus.bytes_per_second / 1e6, static_cast<long long>(bus.samples), transport_ratio);
  fs::remove_all(dir);
  std::printf("local_fps=%.0f cluster1_fps=%.0f cluster2_fps=%.0f ratio1=%.3f ratio2=%.3f chunk_mb=%.2f "
              "raw_dds_mbps=%.0f bus_mbps=%.0f transport_ratio=%.3f transport_path=cross_process\n",
              local_fps, fps1, fps2, fps1 / std::max(1e-9, local_fps), fps2 / std::max(1e-9, local_fps),
              chunk_bytes / 1e6, raw.bytes_per_second / 1e6, bus.bytes_per_second / 1e6, transport_ratio);
  return 0;
}

int BenchDdsPeer(const BenchDdsPeerOptions& o) {
  // Never Cyclone's default interface: the loopback config when nothing is set.
  transport::EnsureDdsConfig(SourcePath("configs/dds/loopback.xml"));
  transport::ThroughputResult r;
  if (o.role == "writer") {
    r = RunBlobWriter(o.mode, o.domain_id, o.topic, o.bytes, o.seconds);
  } else if (o.mode == "raw") {
    r = transport::RawDdsBlobReader(o.domain_id, o.topic, o.seconds, o.bytes);
  } else {
    auto bus = transport::MakeDdsBus(o.domain_id);
    r = transport::BusBlobReader(*bus, o.topic, transport::TrajectoryQos(), o.seconds, o.bytes);
  }
  std::printf("%s\n", PeerLine(o.mode, o.role, r).c_str());
  return 0;
}

}  // namespace heft::cli
