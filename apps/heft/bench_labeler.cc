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
#include <map>
#include <thread>

#include "fmt/format.h"

#include "heft/cluster/process.h"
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

}  // namespace

int BenchLabeler(const BenchLabelerOptions& o) {
  char tmpl[] = "/tmp/heft_bench_labeler_XXXXXX";
  if (::mkdtemp(tmpl) == nullptr) ThrowError("cannot make a temp dir");
  const fs::path dir = tmpl;
  const std::string heft_bin = cluster::ServiceBinary("heft"), labeler_bin = cluster::ServiceBinary("labeler");
  const std::string lib = (dir / "lib").string();
  const std::string gen = "'" + heft_bin + "' motion generate --out '" + lib + "' --count " + std::to_string(o.clips) +
                          " --seed 3 > /dev/null 2>&1";
  if (std::system(gen.c_str()) != 0) ThrowError("bench labeler: could not generate the motion library");
  auto robot = RobotModel::Load(SourcePath("configs/robots/g1.textproto"));
  const config::EnvConfig expert_env = labeler::BuiltinExpertEnvConfig("g1");
  auto motions = MotionLibrary::Open(lib)->LoadSet();
  auto expert = std::make_shared<ReferencePoseExpert>();
  std::printf("bench labeler: %d procedural G1 clips, grid 30:0:5, expert: reference-pose PD on standby gains (torch-free), %d workers\n",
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

  // 3. The farm: coordinator + workers as processes over DDS (loopback).
  double farm_windows_per_core_s = 0, farm_steps_per_core_s = 0;
  {
    ::setenv("CYCLONEDDS_URI", ("file://" + SourcePath("configs/dds/loopback.xml")).c_str(), 0);
    const std::vector<std::string> base = {labeler_bin, "--domain", std::to_string(o.domain_id), "--timeout", "20"};
    auto with = [&](std::vector<std::string> args) {
      auto v = base;
      v.insert(v.end(), args.begin(), args.end());
      return v;
    };
    const std::string db = (dir / "jobs.db").string();
    // CPU time of the farm's processes (coordinator, workers, the submit
    // CLI), measured when they are reaped.
    auto children_cpu_s = [] {
      rusage u{};
      getrusage(RUSAGE_CHILDREN, &u);
      return u.ru_utime.tv_sec + u.ru_stime.tv_sec + 1e-6 * (u.ru_utime.tv_usec + u.ru_stime.tv_usec);
    };
    const double cpu_before = children_cpu_s();
    auto coordinator = cluster::ChildProcess::Spawn(with({"coordinator", "--db", db, "--lease", "60"}),
                                                    (dir / "coordinator.log").string());
    std::vector<cluster::ChildProcess> workers;
    for (int k = 0; k < o.workers; ++k) {
      workers.push_back(cluster::ChildProcess::Spawn(with({"worker", "--id", "bench-" + std::to_string(k)}),
                                                     (dir / ("worker" + std::to_string(k) + ".log")).string()));
    }
    std::this_thread::sleep_for(std::chrono::seconds(2));  // workers load (their first job load is in the timing)
    std::string cmd;
    for (const auto& a : with({"submit", "--motions", lib, "--expert", "builtin:reference", "--robot", "g1"})) {
      cmd += "'" + a + "' ";
    }
    const auto t0 = Clock::now();
    FILE* p = ::popen((cmd + "2>&1").c_str(), "r");
    char buf[256] = "";
    const bool got = std::fgets(buf, sizeof(buf), p) != nullptr;
    ::pclose(p);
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
    const double wall = Since(t0);
    for (auto& w : workers) w.Stop(5);
    coordinator.Stop(5);
    const double cpu_s = children_cpu_s() - cpu_before;
    // The farm labels the same windows as the in-process linear search
    // (same plan: one candidate at a time), so it simulates the same steps.
    // Core-seconds are the CPU time its processes used (from their start,
    // so each worker's first job load is in it).
    const int cores = std::min<int>(o.workers, static_cast<int>(std::thread::hardware_concurrency()));
    farm_windows_per_core_s = windows / cpu_s;
    farm_steps_per_core_s = linear_stats.steps_simulated / cpu_s;
    std::printf("farm:                 %.0f windows in %.1f s wall on %d workers, %.1f CPU-s measured (%.1f core-s of "
                "wall): %.3f windows/CPU-s, %.0f steps/CPU-s (%.3f of raw rollouts; includes job load, leasing, DDS, "
                "SQLite and the coordinator)\n",
                windows, wall, o.workers, cpu_s, wall * cores, farm_windows_per_core_s, farm_steps_per_core_s,
                farm_steps_per_core_s / raw_steps_per_s);
  }
  fs::remove_all(dir);
  std::printf("raw_steps_per_s=%.0f farm_windows_per_core_s=%.3f farm_steps_per_core_s=%.0f farm_ratio=%.3f "
              "linear_rollouts_per_window=%.3f bisection_rollouts_per_window=%.3f bisection_differ_windows=%d windows=%.0f\n",
              raw_steps_per_s, farm_windows_per_core_s, farm_steps_per_core_s, farm_steps_per_core_s / raw_steps_per_s,
              linear_stats.rollouts / windows, bisect_stats.rollouts / windows, differ, windows);
  return 0;
}

}  // namespace heft::cli
