// `heft bench labeler`: the WPC labeler farm's throughput against raw
// expert rollouts in the same run, and the rollouts per window of the
// linear (Algorithm 1) and bisection searches.
#include "apps/heft/bench_labeler.h"

#include <sys/resource.h>

#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <map>
#include <thread>

#include "fmt/format.h"

#include "heft/cluster/process.h"
#include "heft/common/cpu_time.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/labeler/farm_worker.h"
#include "heft/labeler/job_store.h"
#include "heft/motion/motion_library.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/env_config.h"
#include "heft/sim/vector_env.h"
#include "heft/wpc/expert.h"
#include "heft/wpc/window_search.h"

namespace heft::cli {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

void Generate(const std::string& heft_bin, const std::string& lib, int clips, int seed) {
  const std::string gen = "'" + heft_bin + "' motion generate --out '" + lib + "' --count " + std::to_string(clips) +
                          " --seed " + std::to_string(seed) + " > /dev/null 2>&1";
  if (std::system(gen.c_str()) != 0) ThrowError("bench labeler: could not generate the motion library {}", lib);
}

// A process's CPU seconds so far (user + system), from /proc; 0 if gone.
double ProcessCpuSeconds(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const size_t close = stat.rfind(')');  // the command name may hold spaces
  if (close == std::string::npos) return 0;
  std::istringstream fields(stat.substr(close + 2));
  std::string f;
  double ticks = 0;
  for (int i = 3; i <= 15 && fields >> f; ++i) {
    if (i == 14 || i == 15) ticks += std::stod(f);  // utime, stime
  }
  return ticks / static_cast<double>(::sysconf(_SC_CLK_TCK));
}

// The worker's last "stats:" line (FarmWorker::Run logs it at exit) as
// key -> value.
std::map<std::string, double> WorkerStats(const std::string& log_path) {
  std::ifstream in(log_path);
  std::string line, last;
  while (std::getline(in, line)) {
    if (line.find(": stats: ") != std::string::npos) last = line;
  }
  std::map<std::string, double> out;
  const size_t at = last.find(": stats: ");
  if (at == std::string::npos) {
    std::fprintf(stderr, "bench labeler: %s has no stats line (the worker did not exit cleanly): its split is 0\n",
                 log_path.c_str());
    return out;
  }
  std::istringstream kv(last.substr(at + 9));
  for (std::string pair; kv >> pair;) {
    const size_t eq = pair.find('=');
    if (eq == std::string::npos) continue;
    char* end = nullptr;
    const std::string value = pair.substr(eq + 1);
    const double v = std::strtod(value.c_str(), &end);
    if (end != value.c_str() + value.size()) ThrowError("{}: stats line: field {}: value '{}'", log_path, pair.substr(0, eq), value);
    out[pair.substr(0, eq)] = v;
  }
  return out;
}

// A farm run's CPU. Cold: every process of the farm from its start to its
// exit (a farm started for this job). Warm: what the job itself cost a farm
// that was already running (long-lived workers and coordinator): their CPU
// from the submit to the job's end, and the submit CLI.
struct FarmRun {
  int64_t windows = 0;
  int64_t steps_simulated = 0;  // the in-process linear search's (same plan, same steps)
  double wall_s = 0;
  double cpu_s = 0;  // every farm process, the submit CLI included
  double coordinator_start_cpu_s = 0, coordinator_job_cpu_s = 0, submit_cpu_s = 0;
  double worker_start_cpu_s = 0;  // the workers' CPU before the submit: process start, DDS discovery, idle polls
  double worker_job_cpu_s = 0;    // after it
  // Summed over the workers (wall seconds inside them).
  double label_s = 0, load_s = 0, lease_wait_s = 0, send_s = 0, lease_requests = 0;
  double warm_cpu_s() const { return worker_job_cpu_s + coordinator_job_cpu_s + submit_cpu_s; }
};

FarmRun RunFarm(const BenchLabelerOptions& o, const std::string& labeler_bin, const fs::path& dir, const std::string& lib,
                const LabelStats& in_process) {
  FarmRun run;
  run.windows = in_process.windows;
  run.steps_simulated = in_process.steps_simulated;
  fs::create_directories(dir);
  const std::vector<std::string> base = {labeler_bin, "--domain", std::to_string(o.domain_id), "--timeout", "20"};
  auto with = [&](std::vector<std::string> args) {
    auto v = base;
    v.insert(v.end(), args.begin(), args.end());
    return v;
  };
  const std::string db = (dir / "jobs.db").string();
  // CPU time of the farm's processes (coordinator, workers, the submit
  // CLI), measured when they are reaped.
  auto children_cpu_s = [] { return CpuSeconds(RUSAGE_CHILDREN); };
  const double cpu_before = children_cpu_s();
  auto coordinator = cluster::ChildProcess::Spawn(with({"coordinator", "--db", db, "--lease", "60"}),
                                                  (dir / "coordinator.log").string());
  std::vector<cluster::ChildProcess> workers;
  for (int k = 0; k < o.workers; ++k) {
    workers.push_back(cluster::ChildProcess::Spawn(with({"worker", "--id", "bench-" + std::to_string(k)}),
                                                   (dir / ("worker" + std::to_string(k) + ".log")).string()));
  }
  std::this_thread::sleep_for(std::chrono::seconds(2));  // workers start (their CPU so far: worker_start_cpu_s)
  run.coordinator_start_cpu_s = ProcessCpuSeconds(coordinator.pid());
  for (auto& w : workers) run.worker_start_cpu_s += ProcessCpuSeconds(w.pid());
  std::string cmd;
  for (const auto& a : with({"submit", "--motions", lib, "--expert", "builtin:reference", "--robot", "g1"})) {
    cmd += "'" + a + "' ";
  }
  const auto t0 = Clock::now();
  const double before_submit = children_cpu_s();
  FILE* p = ::popen((cmd + "2>&1").c_str(), "r");
  char buf[256] = "";
  const bool got = std::fgets(buf, sizeof(buf), p) != nullptr;
  ::pclose(p);
  run.submit_cpu_s = children_cpu_s() - before_submit;
  std::string job = got ? buf : "";
  while (!job.empty() && (job.back() == '\n' || job.back() == '\r')) job.pop_back();
  if (job.rfind("job-", 0) != 0) ThrowError("bench labeler: submit failed: {}", job);
  auto store = labeler::JobStore::Open(db);
  for (labeler::JobState state; (state = store->GetJob(job).state) != labeler::JobState::kDone;) {
    if (state == labeler::JobState::kFailed) {
      ThrowError("bench labeler: job {} failed; see the worker logs in {}", job, dir.string());
    }
    if (Since(t0) > 1800) ThrowError("bench labeler: the farm did not finish in 30 min");
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  run.wall_s = Since(t0);
  run.coordinator_job_cpu_s = ProcessCpuSeconds(coordinator.pid()) - run.coordinator_start_cpu_s;
  double worker_end = 0;
  for (auto& w : workers) worker_end += ProcessCpuSeconds(w.pid());
  run.worker_job_cpu_s = worker_end - run.worker_start_cpu_s;
  for (auto& w : workers) w.Stop(5);
  coordinator.Stop(5);
  run.cpu_s = children_cpu_s() - cpu_before;
  for (int k = 0; k < o.workers; ++k) {
    const auto st = WorkerStats((dir / ("worker" + std::to_string(k) + ".log")).string());
    auto get = [&](const char* key) { return st.count(key) ? st.at(key) : 0.0; };
    run.label_s += get("label_s");
    run.load_s += get("load_s");
    run.lease_wait_s += get("lease_wait_s");
    run.send_s += get("send_s");
    run.lease_requests += get("lease_requests");
  }
  return run;
}

// One farm run's lines: cold and warm, and the CPU by cause.
void PrintFarmRun(const std::string& name, const FarmRun& r, double raw_steps_per_s) {
  const double rollouts_cpu = r.steps_simulated / raw_steps_per_s;  // the same steps at the raw rate
  std::printf("farm, %s: %lld windows in %.1f s wall; cold (the farm's processes started for it) %.1f CPU-s, %.3f of "
              "raw rollouts; warm (a running farm: from the submit to the end, and the submit CLI) %.1f CPU-s, %.3f "
              "of raw\n",
              name.c_str(), static_cast<long long>(r.windows), r.wall_s, r.cpu_s, rollouts_cpu / r.cpu_s,
              r.warm_cpu_s(), rollouts_cpu / r.warm_cpu_s());
  const double exits = r.cpu_s - r.worker_start_cpu_s - r.worker_job_cpu_s - r.coordinator_start_cpu_s -
                       r.coordinator_job_cpu_s - r.submit_cpu_s;
  std::printf("  CPU-s by cause: the rollouts at the raw rate %.2f; workers' labeling beyond it %.2f; the submit CLI "
              "%.2f; the coordinator during the job %.2f; process starts (workers %.2f, coordinator %.2f); exits and "
              "idle after the job %.2f\n",
              rollouts_cpu, r.worker_job_cpu_s - rollouts_cpu, r.submit_cpu_s, r.coordinator_job_cpu_s,
              r.worker_start_cpu_s, r.coordinator_start_cpu_s, exits);
  std::printf("  inside the workers (wall s, summed): labeling %.2f (of it job and motion loads %.2f), lease waits %.2f "
              "over %.0f requests answered with work (%.1f ms each), result sends %.2f\n",
              r.label_s, r.load_s, r.lease_wait_s, r.lease_requests,
              r.lease_requests > 0 ? 1e3 * r.lease_wait_s / r.lease_requests : 0.0, r.send_s);
}

}  // namespace

int BenchLabeler(const BenchLabelerOptions& o) {
  char tmpl[] = "/tmp/heft_bench_labeler_XXXXXX";
  if (::mkdtemp(tmpl) == nullptr) ThrowError("cannot make a temp dir");
  const fs::path dir = tmpl;
  const std::string heft_bin = cluster::ServiceBinary("heft"), labeler_bin = cluster::ServiceBinary("labeler");
  const std::string lib = (dir / "lib").string();
  Generate(heft_bin, lib, o.clips, 3);
  auto robot = RobotModel::Load(SourcePath("configs/robots/g1.textproto"));
  const config::EnvConfig expert_env = labeler::BuiltinExpertEnvConfig("g1");
  auto motions = MotionLibrary::Open(lib)->LoadSet();
  auto expert = std::make_shared<ReferencePoseExpert>();
  std::printf("bench labeler: %d procedural G1 clips, grid 30:0:5, expert: reference-pose PD on standby gains (built in), %d workers\n",
              o.clips, o.workers);
  std::printf("machine: %u cores (check it is otherwise idle)\n", std::thread::hardware_concurrency());

  // 1. Raw expert rollouts: the labeling env (noise and DR off), one env per
  // grid load, stepped with the expert on one thread, no search around it.
  SearchSettings settings;
  double raw_steps_per_s = 0;
  {
    const auto c = LabelingEnvConfig(expert_env, settings, static_cast<int>(settings.grid_kg.size()), 1);
    VectorEnv env(c, robot, motions);
    std::vector<float> actions(static_cast<size_t>(env.num_envs()) * robot->num_joints());
    env.Reset();
    int64_t steps = 0;
    const auto t0 = Clock::now();
    while (Since(t0) < o.seconds) {
      expert->Act(env, actions.data());
      env.Step(actions.data());
      steps += env.num_envs();
    }
    raw_steps_per_s = steps / Since(t0);
    std::printf("raw expert rollouts:  %.0f control steps/s on 1 core\n", raw_steps_per_s);
  }

  // 2. In process, both searches (also the farm's reference).
  LabelStats linear_stats, bisect_stats;
  config::PayloadCapsFile linear, bisect;
  {
    LabelerOptions lo;
    lo.num_threads = 1;
    lo.candidates_per_round = 1;  // Algorithm 1's order: the fewest rollouts
    WindowLabeler l(expert_env, robot, motions, expert, settings, lo);
    linear = LabelAllInProcess(l, "builtin:reference", &linear_stats);
    SearchSettings b = settings;
    b.method = SearchSettings::Method::kBisection;
    WindowLabeler lb(expert_env, robot, motions, expert, b, lo);
    bisect = LabelAllInProcess(lb, "builtin:reference", &bisect_stats);
  }
  std::map<double, int> histogram;
  for (const auto& m : linear.motions()) {
    for (double c : m.cap_kg()) ++histogram[c];
  }
  std::string hist;
  for (const auto& [cap, n] : histogram) hist += fmt::format(" {:g}kg:{}", cap, n);
  std::printf("caps (linear):       %s\n", hist.c_str());
  int differ = 0;
  for (int m = 0; m < linear.motions_size(); ++m) {
    for (int w = 0; w < linear.motions(m).cap_kg_size(); ++w) differ += linear.motions(m).cap_kg(w) != bisect.motions(m).cap_kg(w);
  }
  const double windows = static_cast<double>(linear_stats.windows);
  std::printf("linear (Algorithm 1): %.0f windows, %.2f rollouts/window, %.2f windows/s in process\n", windows,
              linear_stats.rollouts / windows, windows / linear_stats.seconds);
  std::printf("bisection:            %.2f rollouts/window (%.0f%% fewer), labels differ on %d of %.0f windows\n",
              bisect_stats.rollouts / windows, 100.0 * (1.0 - static_cast<double>(bisect_stats.rollouts) / linear_stats.rollouts),
              differ, windows);

  // 3. The farm: coordinator + workers as processes over DDS (loopback), on
  // this job and on a larger one (a farm's fixed costs, process start and
  // the first loads, weigh less on a long job).
  ::setenv("CYCLONEDDS_URI", ("file://" + SourcePath("configs/dds/loopback.xml")).c_str(), 0);
  const FarmRun small = RunFarm(o, labeler_bin, dir / "small", lib, linear_stats);
  PrintFarmRun(fmt::format("{} clips", o.clips), small, raw_steps_per_s);
  FarmRun large;
  if (o.large_clips > 0) {
    const std::string large_lib = (dir / "lib_large").string();
    Generate(heft_bin, large_lib, o.large_clips, 4);
    LabelStats large_stats;
    {
      LabelerOptions lo;
      lo.num_threads = 1;
      lo.candidates_per_round = 1;
      WindowLabeler l(expert_env, robot, MotionLibrary::Open(large_lib)->LoadSet(), expert, settings, lo);
      LabelAllInProcess(l, "builtin:reference", &large_stats);
    }
    std::printf("larger job:           %d clips, %lld windows, %.2f windows/s in process\n", o.large_clips,
                static_cast<long long>(large_stats.windows), large_stats.windows / large_stats.seconds);
    large = RunFarm(o, labeler_bin, dir / "large", large_lib, large_stats);
    PrintFarmRun(fmt::format("{} clips", o.large_clips), large, raw_steps_per_s);
  }
  fs::remove_all(dir);
  // farm_ratio: the cold figure on the first job (what the bench has always
  // printed); large_*: the larger job, cold and warm.
  auto ratio = [&](const FarmRun& r, double cpu_s) { return cpu_s > 0 ? r.steps_simulated / cpu_s / raw_steps_per_s : 0.0; };
  std::printf("raw_steps_per_s=%.0f farm_windows_per_core_s=%.3f farm_steps_per_core_s=%.0f farm_ratio=%.3f "
              "farm_ratio_warm=%.3f linear_rollouts_per_window=%.3f bisection_rollouts_per_window=%.3f "
              "bisection_differ_windows=%d windows=%.0f large_windows=%lld large_farm_ratio=%.3f "
              "large_farm_ratio_warm=%.3f\n",
              raw_steps_per_s, small.windows / small.cpu_s, small.steps_simulated / small.cpu_s,
              ratio(small, small.cpu_s), ratio(small, small.warm_cpu_s()), linear_stats.rollouts / windows,
              bisect_stats.rollouts / windows, differ, windows, static_cast<long long>(large.windows),
              ratio(large, large.cpu_s), ratio(large, large.warm_cpu_s()));
  return 0;
}

}  // namespace heft::cli
