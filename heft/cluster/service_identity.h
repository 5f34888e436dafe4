// Who a service process is (host, pid, a random incarnation per start) and
// the clock its heartbeats carry.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

#include "heft/cluster.pb.h"

namespace heft::cluster {

class ServiceIdentity {
 public:
  ServiceIdentity(std::string id, Heartbeat::Role role);

  const std::string& id() const { return id_; }
  Heartbeat::Role role() const { return role_; }
  uint64_t incarnation() const { return incarnation_; }
  double uptime_s() const;

  // A heartbeat with id, role, host, pid, incarnation, wall time and uptime set.
  Heartbeat NewHeartbeat(const std::string& state) const;

 private:
  std::string id_;
  Heartbeat::Role role_;
  std::string host_;
  int pid_ = 0;
  uint64_t incarnation_ = 0;
  std::chrono::steady_clock::time_point start_;
};

// Seconds since the Unix epoch.
double WallTime();

// "<host>-<pid>": a default id for a service started without one.
std::string DefaultServiceId(const std::string& prefix);

}  // namespace heft::cluster
