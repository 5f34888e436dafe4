// The LCM adapter: one lcm::LCM instance (UDP multicast, or memq:// in
// process) with typed publish/subscribe over the heft_lcm messages. liblcm
// stays behind the pimpl; this header needs only the generated types.
//
// Default URL: $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0.
// ttl=0 keeps packets on this host (multicast loopback). UDP multicast also
// joins the group on the interface the multicast route names, normally the
// external interface: run tests in their own network namespace with a
// 224.0.0.0/4 route on lo (docs/teleop.md).
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "heft/transport/lcm_messages.h"

namespace heft {

inline constexpr const char* kLcmFallbackUrl = "udpm://239.255.76.67:7667?ttl=0";

// $LCM_DEFAULT_URL if set and non-empty, else kLcmFallbackUrl.
std::string DefaultLcmUrl();

struct LcmEndpointCounters {
  int64_t published = 0;
  int64_t publish_failures = 0;
  int64_t received = 0;         // messages delivered to a subscription
  int64_t decode_failures = 0;  // received bytes that were not the subscribed type
  int64_t handler_errors = 0;   // handlers that threw (caught, message dropped)
};

// Not thread-safe: publish, subscribe and handle from one thread (handlers
// run inside HandleFor on the calling thread).
class LcmEndpoint {
 public:
  // Raw bytes of one message; `recv_utime` is LCM's receive time (µs).
  using RawHandler = std::function<void(const std::string& channel, const uint8_t* data, size_t size,
                                        int64_t recv_utime)>;

  // Opens `url` ("" = DefaultLcmUrl()). Throws heft::Error naming the URL if
  // LCM cannot open it (bad provider, no multicast route, ...).
  explicit LcmEndpoint(const std::string& url = "");
  ~LcmEndpoint();
  LcmEndpoint(const LcmEndpoint&) = delete;
  LcmEndpoint& operator=(const LcmEndpoint&) = delete;

  const std::string& url() const { return url_; }

  // Encodes and publishes. Returns false (and counts it) if LCM refused.
  template <typename T>
  bool Publish(const std::string& channel, const T& msg) {
    const std::vector<uint8_t> bytes = EncodeLcm(msg);
    return PublishBytes(channel, bytes.data(), bytes.size());
  }
  bool PublishBytes(const std::string& channel, const void* data, size_t size);

  // Calls handler(channel, msg) for each message on `channel` (an LCM regex)
  // that decodes as T. Bytes that do not decode are counted in
  // decode_failures and dropped; a handler that throws is counted in
  // handler_errors; nothing propagates out of LCM's dispatch.
  template <typename T>
  void Subscribe(const std::string& channel, std::function<void(const std::string&, const T&)> handler) {
    SubscribeBytes(channel, [this, handler = std::move(handler)](const std::string& ch, const uint8_t* data,
                                                                  size_t size, int64_t) {
      T msg;
      if (!DecodeLcm(data, size, &msg)) {
        ++counters_.decode_failures;
        return;
      }
      handler(ch, msg);
    });
  }
  void SubscribeBytes(const std::string& channel, RawHandler handler);

  // Waits up to timeout_s (0 = poll) for one message and dispatches it.
  // Returns 1 if a message was handled, 0 on timeout. Throws heft::Error if
  // LCM reports an error.
  int HandleFor(double timeout_s);
  // Dispatches every message already waiting; returns how many.
  int HandleAvailable();

  // A file descriptor that becomes readable when messages wait (poll loops).
  int fileno() const;

  const LcmEndpointCounters& counters() const { return counters_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  std::string url_;
  LcmEndpointCounters counters_;
};

}  // namespace heft
