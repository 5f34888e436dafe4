#include "heft/cluster/service_identity.h"

#include <unistd.h>

#include <random>

namespace heft::cluster {
namespace {

std::string HostName() {
  char buf[256] = "";
  if (::gethostname(buf, sizeof(buf) - 1) != 0) return "unknown";
  return buf;
}

}  // namespace

ServiceIdentity::ServiceIdentity(std::string id, Heartbeat::Role role)
    : id_(std::move(id)), role_(role), host_(HostName()), pid_(static_cast<int>(::getpid())),
      start_(std::chrono::steady_clock::now()) {
  std::random_device rd;
  incarnation_ = (static_cast<uint64_t>(rd()) << 32) ^ rd() ^ static_cast<uint64_t>(WallTime() * 1e6);
  if (incarnation_ == 0) incarnation_ = 1;
}

double ServiceIdentity::uptime_s() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

Heartbeat ServiceIdentity::NewHeartbeat(const std::string& state) const {
  Heartbeat h;
  h.set_id(id_);
  h.set_role(role_);
  h.set_state(state);
  h.set_host(host_);
  h.set_pid(pid_);
  h.set_incarnation(incarnation_);
  h.set_wall_time(WallTime());
  h.set_uptime_s(uptime_s());
  return h;
}

double WallTime() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::string DefaultServiceId(const std::string& prefix) {
  return prefix + "-" + HostName() + "-" + std::to_string(::getpid());
}

}  // namespace heft::cluster
