#include "heft/cluster/cluster_status.h"

#include <algorithm>
#include <chrono>
#include <map>

#include "fmt/format.h"
#include "heft/transport/topics.h"

namespace heft::cluster {

std::vector<Heartbeat> CollectHeartbeats(transport::Bus& bus, double wait_s) {
  auto reader = bus.CreateReader(transport::kStatusTopic, transport::StatusQos());
  std::map<std::string, Heartbeat> latest;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(wait_s);
  transport::Sample s;
  while (true) {
    const double left = std::chrono::duration<double>(deadline - std::chrono::steady_clock::now()).count();
    if (left <= 0) break;
    if (!reader->Take(&s, left)) continue;
    Heartbeat h;
    if (!h.ParseFromString(s.payload) || h.id().empty()) continue;
    auto it = latest.find(h.id());
    if (it == latest.end() || it->second.wall_time() <= h.wall_time()) latest[h.id()] = h;
  }
  std::vector<Heartbeat> out;
  for (auto& [id, h] : latest) out.push_back(h);
  std::sort(out.begin(), out.end(), [](const Heartbeat& a, const Heartbeat& b) {
    return a.role() != b.role() ? a.role() < b.role() : a.id() < b.id();
  });
  return out;
}

std::string FormatStatusTable(const std::vector<Heartbeat>& beats, double now) {
  int64_t learner_version = 0;
  for (const auto& h : beats) {
    if (h.role() == Heartbeat::LEARNER) learner_version = std::max(learner_version, h.version());
  }
  std::string out = fmt::format("{:<16} {:<14} {:<26} {:>8} {:>6} {:>9} {:>8} {:>10}\n", "SERVICE", "ROLE", "STATE",
                                "VERSION", "LAG", "FRAMES/S", "CHUNKS", "LAST BEAT");
  for (const auto& h : beats) {
    std::string role = Heartbeat::Role_Name(h.role());
    std::transform(role.begin(), role.end(), role.begin(), [](unsigned char c) { return std::tolower(c); });
    std::string lag = "-";
    if (h.role() == Heartbeat::ROLLOUT_WORKER && learner_version > 0 && h.version() > 0) {
      lag = std::to_string(learner_version - h.version());
    } else if (h.role() == Heartbeat::LEARNER) {
      lag = fmt::format("{:.2f}", h.mean_lag());
    }
    out += fmt::format("{:<16} {:<14} {:<26} {:>8} {:>6} {:>9.0f} {:>8} {:>9.1f}s\n", h.id(), role, h.state(),
                       h.version(), lag, h.frames_per_second(), h.chunks(), std::max(0.0, now - h.wall_time()));
    if (h.role() == Heartbeat::LEARNER) {
      out += fmt::format("{:<16} iteration {} | accepted {} dropped(lag) {} rejected {} | lag histogram [", "",
                         h.iteration(), h.chunks_accepted(), h.chunks_dropped_lag(), h.chunks_rejected());
      for (int k = 0; k < h.lag_histogram_size(); ++k) out += (k ? " " : "") + std::to_string(h.lag_histogram(k));
      out += "]" + (h.message().empty() ? std::string() : " | " + h.message()) + "\n";
      // The workers the learner hears from (chunks accepted, summed over
      // incarnations): in a compose network the status reader usually
      // reaches only the hubs, and this line is how it sees replicas join.
      std::map<std::string, int64_t> accepted;
      for (const auto& w : h.worker_chunks()) accepted[w.worker_id()] += w.accepted();
      if (!accepted.empty()) {
        out += fmt::format("{:<16} workers {}:", "", accepted.size());
        for (const auto& [id, n] : accepted) out += fmt::format(" {}={}", id, n);
        out += "\n";
      }
    }
  }
  if (beats.empty()) out += "(no service heartbeats on this domain)\n";
  return out;
}

}  // namespace heft::cluster
