// SIGINT / SIGTERM raise a process-wide stop flag that service loops poll.
#pragma once

#include <atomic>

namespace heft::cluster {

// Installs the handlers (idempotent) and returns the flag.
const std::atomic<bool>& InstallStopSignals();

}  // namespace heft::cluster
