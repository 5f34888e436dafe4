#include "apps/heft/chaos_commands.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <exception>
#include <thread>

#include <fmt/format.h>

#include "heft/chaos/cluster_chaos.h"
#include "heft/chaos/labeler_chaos.h"
#include "heft/cluster/stop_signal.h"
#include "heft/common/error.h"
#include "heft/common/mount_namespace.h"
#include "heft/common/paths.h"
#include "heft/transport/dds_bus.h"

namespace heft::cli {
namespace {

// faults, recovered, worst recovery over every kind.
void Totals(const chaos::FaultTally (&faults)[chaos::kNumFaultKinds], int* injected, int* recovered, double* worst) {
  for (const auto& t : faults) {
    *injected += t.injected;
    *recovered += t.recovered;
    *worst = std::max(*worst, t.worst_recovery_s);
  }
}

}  // namespace

int ChaosCommand(const ChaosOptions& o) {
  const bool labeler = o.what == "labeler" || o.what == "all";
  const bool cluster = o.what == "cluster" || o.what == "all";
  if (!labeler && !cluster) ThrowError("heft chaos: '{}': expected labeler, cluster or all", o.what);
  // Cyclone's ports are 7400 + 250 x domain: above domain 101 they reach
  // Linux's ephemeral range.
  const int highest = o.domain + (labeler && cluster ? 11 : cluster ? 1 : 0);
  if (o.domain < 0 || highest > 101) {
    ThrowError("heft chaos {}: --domain {}: the soak uses DDS domains {} to {}; expected them in [0, 101]", o.what,
               o.domain, o.domain, highest);
  }
  // Full-disk faults mount a tmpfs: only in a mount namespace of our own
  // (re-executed into one here, before any thread starts).
  bool disk_full = cluster && o.disk_full;
  if (disk_full && !InOwnMountNamespace()) {
    std::string why;
    if (o.argv != nullptr) ReexecInOwnMountNamespace(o.argc, o.argv, &why);
    if (why.empty()) why = "not in a mount namespace of its own";
    std::fprintf(stderr, "heft chaos: the full-disk faults are left out: %s (--no-disk-full says so quietly)\n",
                 why.c_str());
    disk_full = false;
  }
  const std::string dir = !o.dir.empty() ? o.dir
                                         : fmt::format("{}/runs/chaos/{}-{}-{}", SourceDir(), o.what, o.seed,
                                                       static_cast<long long>(std::time(nullptr)));
  std::printf("heft chaos %s: %.1f min of faults, seed %llu, %d workers, in %s\n", o.what.c_str(), o.minutes,
              static_cast<unsigned long long>(o.seed), o.workers, dir.c_str());
  std::fflush(stdout);
  // Both soaks at once for `all` (a deployment meets their faults together),
  // on their own DDS domains. CYCLONEDDS_URI is set before the threads
  // start (setenv is not thread-safe).
  transport::EnsureDdsConfig(SourcePath("configs/dds/loopback.xml"));
  const std::atomic<bool>& signal_stop = cluster::InstallStopSignals();  // Ctrl-C stops the soaks and their services
  // The labeler's stop: a signal, or the cluster soak failing to start.
  std::atomic<bool> labeler_stop{false}, cluster_running{true};
  std::thread relay([&] {
    while (cluster_running.load() && !labeler_stop.load()) {
      if (signal_stop.load()) labeler_stop = true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  chaos::LabelerChaosReport lr;
  chaos::ClusterChaosReport cr;
  std::exception_ptr labeler_error;
  std::thread labeler_thread;
  if (labeler) {
    chaos::LabelerChaosOptions lo;
    lo.minutes = o.minutes;
    lo.seed = o.seed;
    lo.workers = o.workers;
    lo.domain = o.domain;
    lo.dir = cluster ? dir + "/labeler" : dir;
    lo.stop = &labeler_stop;
    labeler_thread = std::thread([lo, &lr, &labeler_error] {
      try {
        lr = chaos::RunLabelerChaos(lo);
      } catch (...) {
        labeler_error = std::current_exception();
      }
    });
  }
  if (cluster) {
    chaos::ClusterChaosOptions co;
    co.minutes = o.minutes;
    co.seed = o.seed;
    co.workers = o.workers;
    co.domain = o.domain + (labeler ? 10 : 0);
    co.dir = labeler ? dir + "/cluster" : dir;
    co.iterations = o.iterations;
    co.disk_full = disk_full;
    co.stop = &signal_stop;
    try {
      cr = chaos::RunClusterChaos(co);
    } catch (...) {
      labeler_stop = true;  // the labeler soak ends too, and its farm with it
      cluster_running = false;
      relay.join();
      if (labeler_thread.joinable()) labeler_thread.join();
      throw;
    }
  }
  // The relay keeps passing a signal on until the labeler soak is done.
  if (labeler_thread.joinable()) labeler_thread.join();
  cluster_running = false;
  relay.join();
  if (labeler_error) std::rethrow_exception(labeler_error);

  int injected = 0, recovered = 0;
  double worst = 0;
  size_t broken = 0;
  if (labeler) {
    std::printf("labeler farm:\n%s", chaos::FormatLabelerChaosReport(lr).c_str());
    Totals(lr.faults, &injected, &recovered, &worst);
    broken += lr.broken.size();
  }
  if (cluster) {
    std::printf("cluster:\n%s", chaos::FormatClusterChaosReport(cr).c_str());
    Totals(cr.faults, &injected, &recovered, &worst);
    broken += cr.broken.size();
  }
  std::printf("what=%s faults=%d recovered=%d worst_recovery_s=%.1f broken=%zu", o.what.c_str(), injected, recovered,
              worst, broken);
  if (labeler) std::printf(" labeler_jobs=%d labeler_windows=%d", lr.jobs, lr.windows);
  if (cluster) {
    std::printf(" learner_iterations=%lld/%d disk_full=%d disk_full_refusals=%lld",
                static_cast<long long>(cr.iterations), cr.budget, disk_full ? 1 : 0,
                static_cast<long long>(cr.disk_full_refusals));
  }
  std::printf("\n");
  return broken == 0 ? 0 : 1;
}

}  // namespace heft::cli
