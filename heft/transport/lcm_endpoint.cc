#include "heft/transport/lcm_endpoint.h"

#include <cerrno>
#include <cmath>
#include <cstring>
#include <cstdlib>
#include <vector>

#include <lcm/lcm-cpp.hpp>

#include "heft/common/error.h"
#include "heft/common/logging.h"

namespace heft {

std::string DefaultLcmUrl() {
  const char* env = std::getenv("LCM_DEFAULT_URL");
  return env != nullptr && env[0] != '\0' ? std::string(env) : std::string(kLcmFallbackUrl);
}

struct LcmEndpoint::Impl {
  explicit Impl(const std::string& url) : lcm(url) {}
  // One handler object per subscription; LCM keeps raw pointers to them.
  struct Subscription {
    LcmEndpoint* owner = nullptr;
    RawHandler handler;
    void Handle(const lcm::ReceiveBuffer* rbuf, const std::string& channel) {
      ++owner->counters_.received;
      try {
        handler(channel, static_cast<const uint8_t*>(rbuf->data), rbuf->data_size, rbuf->recv_utime);
      } catch (const std::exception& e) {
        ++owner->counters_.handler_errors;
        GetLogger("lcm")->warn("handler for {} threw: {}", channel, e.what());
      } catch (...) {
        ++owner->counters_.handler_errors;
      }
    }
  };
  lcm::LCM lcm;
  std::vector<std::unique_ptr<Subscription>> subscriptions;
};

LcmEndpoint::LcmEndpoint(const std::string& url) : url_(url.empty() ? DefaultLcmUrl() : url) {
  impl_ = std::make_unique<Impl>(url_);
  if (!impl_->lcm.good()) {
    ThrowError("LCM URL '{}': LCM could not open it (bad provider or options; for udpm, no multicast route?)",
               url_);
  }
}

LcmEndpoint::~LcmEndpoint() = default;

bool LcmEndpoint::PublishBytes(const std::string& channel, const void* data, size_t size) {
  if (impl_->lcm.publish(channel, data, static_cast<unsigned int>(size)) != 0) {
    ++counters_.publish_failures;
    return false;
  }
  ++counters_.published;
  return true;
}

void LcmEndpoint::SubscribeBytes(const std::string& channel, RawHandler handler) {
  auto sub = std::make_unique<Impl::Subscription>();
  sub->owner = this;
  sub->handler = std::move(handler);
  impl_->lcm.subscribe(channel, &Impl::Subscription::Handle, sub.get());
  impl_->subscriptions.push_back(std::move(sub));
}

int LcmEndpoint::HandleFor(double timeout_s) {
  const int ms = timeout_s <= 0 ? 0 : static_cast<int>(std::ceil(timeout_s * 1000.0));
  errno = 0;
  const int rc = impl_->lcm.handleTimeout(ms);
  // A signal during LCM's wait (SIGCONT after a SIGSTOP, a profiler's
  // timer) interrupts its select(): nothing was handled, nothing is wrong.
  if (rc < 0 && errno == EINTR) return 0;
  if (rc < 0) ThrowError("LCM URL '{}': handle failed: {}", url_, std::strerror(errno));
  return rc > 0 ? 1 : 0;
}

int LcmEndpoint::HandleAvailable() {
  int n = 0;
  while (HandleFor(0) > 0) ++n;
  return n;
}

int LcmEndpoint::fileno() const { return impl_->lcm.getFileno(); }

}  // namespace heft
