// Collects every service's heartbeats from the status topic on a thread, so
// a test can wait for a condition on the newest beats.
#pragma once

#include <atomic>
#include <chrono>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "heft/cluster.pb.h"
#include "heft/transport/bus.h"
#include "heft/transport/topics.h"

namespace heft::testing {

class StatusWatcher {
 public:
  explicit StatusWatcher(transport::Bus& bus)
      : reader_(bus.CreateReader(transport::kStatusTopic, transport::StatusQos())), thread_([this] { Loop(); }) {}
  ~StatusWatcher() {
    stop_ = true;
    thread_.join();
  }

  // Newest beat per service id.
  std::map<std::string, cluster::Heartbeat> Latest() {
    std::lock_guard<std::mutex> lock(mu_);
    return latest_;
  }
  std::vector<cluster::Heartbeat> History(const std::string& id) {
    std::lock_guard<std::mutex> lock(mu_);
    return history_[id];
  }
  bool Has(const std::string& id) {
    std::lock_guard<std::mutex> lock(mu_);
    return latest_.count(id) > 0;
  }
  cluster::Heartbeat Get(const std::string& id) {
    std::lock_guard<std::mutex> lock(mu_);
    return latest_.count(id) ? latest_[id] : cluster::Heartbeat();
  }
  // Polls `condition` on the newest beats until it holds or timeout_s passes.
  bool WaitFor(const std::function<bool(StatusWatcher&)>& condition, double timeout_s) {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
    while (std::chrono::steady_clock::now() < deadline) {
      if (condition(*this)) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return condition(*this);
  }

 private:
  void Loop() {
    transport::Sample s;
    while (!stop_) {
      if (!reader_->Take(&s, 0.1)) continue;
      cluster::Heartbeat h;
      if (!h.ParseFromString(s.payload)) continue;
      std::lock_guard<std::mutex> lock(mu_);
      latest_[h.id()] = h;
      history_[h.id()].push_back(h);
    }
  }

  std::unique_ptr<transport::Reader> reader_;
  std::atomic<bool> stop_{false};
  std::mutex mu_;
  std::map<std::string, cluster::Heartbeat> latest_;
  std::map<std::string, std::vector<cluster::Heartbeat>> history_;
  std::thread thread_;
};

}  // namespace heft::testing
