#include "apps/heft/chaos_commands.h"

#include <cstdio>
#include <ctime>

#include <fmt/format.h>

#include "heft/chaos/labeler_chaos.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"

namespace heft::cli {

int ChaosCommand(const ChaosOptions& o) {
  if (o.what == "cluster" || o.what == "all") {
    ThrowError("heft chaos {}: the cluster soak is not built yet; `heft chaos labeler` is (docs/labeler.md)", o.what);
  }
  if (o.what != "labeler") ThrowError("heft chaos: '{}': expected labeler (cluster and all are not built yet)", o.what);
  chaos::LabelerChaosOptions lo;
  lo.minutes = o.minutes;
  lo.seed = o.seed;
  lo.workers = o.workers;
  lo.domain = o.domain;
  lo.dir = o.dir;
  if (lo.dir.empty()) {
    lo.dir = fmt::format("{}/runs/chaos/labeler-{}-{}", SourceDir(), o.seed, static_cast<long long>(std::time(nullptr)));
  }
  std::printf("heft chaos labeler: %.1f min of faults, seed %llu, %d workers, DDS domain %d, in %s\n", o.minutes,
              static_cast<unsigned long long>(o.seed), o.workers, o.domain, lo.dir.c_str());
  std::fflush(stdout);
  const chaos::LabelerChaosReport report = chaos::RunLabelerChaos(lo);
  std::printf("%s", chaos::FormatLabelerChaosReport(report).c_str());
  int injected = 0, recovered = 0;
  double worst = 0;
  for (const auto& t : report.faults) {
    injected += t.injected;
    recovered += t.recovered;
    worst = std::max(worst, t.worst_recovery_s);
  }
  std::printf("faults=%d recovered=%d worst_recovery_s=%.1f jobs=%d windows=%d integrity_checks=%d broken=%zu\n",
              injected, recovered, worst, report.jobs, report.windows, report.integrity_checks, report.broken.size());
  return report.ok() ? 0 : 1;
}

}  // namespace heft::cli
