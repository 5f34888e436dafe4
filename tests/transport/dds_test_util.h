// Helpers for the transport tests: pinning Cyclone to loopback, topic names
// private to this process, bounded polling.
#pragma once

#include <fmt/format.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <string>
#include <thread>

#include "heft/transport/dds_config.h"

namespace heft::transport::testing {

// Domain ids of the DDS tests, one per test so no two see each other (a
// domain is a separate set of ports). Kept apart from the services' default
// domain 0.
enum TestDomain : int {
  kDomainConfig = 40,
  kDomainOrder = 41,
  kDomainBackPressure = 42,
  kDomainKeepLast = 43,
  kDomainLateJoiner = 44,
  kDomainLargeSample = 45,
  kDomainWriterReplaced = 46,
  kDomainMatched = 47,
  kDomainErrors = 48,
  kDomainShapes = 49,
  kDomainProcOrder = 50,
  kDomainProcBackPressure = 51,
  kDomainProcLateJoiner = 52,
  kDomainProcWriterReplaced = 53,
  kDomainProcKeepLastStalled = 54,
  kDomainBenchRaw = 55,
  kDomainBenchBus = 56,
};

// Points CYCLONEDDS_URI at the loopback config (the XML itself, which Cyclone
// accepts in place of a file URI), so nothing a test starts leaves loopback.
// Overwrites whatever the shell set. Call before creating a DDS Bus.
inline void PinCycloneToLoopback() { ::setenv("CYCLONEDDS_URI", DdsConfigXml(LoopbackDdsOptions()).c_str(), 1); }

// A topic name private to this process: two runs of the tests on one machine
// (same domain ids) never exchange samples or count each other as matched.
inline std::string UniqueTopic(const std::string& base) { return fmt::format("{}_{}", base, ::getpid()); }

// Polls `done` every 2 ms until it holds or `timeout_s` passes; returns it.
template <typename Pred>
bool WaitFor(Pred done, double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return done();
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  return true;
}

}  // namespace heft::transport::testing
