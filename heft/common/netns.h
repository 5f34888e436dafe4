// Running a process in a network namespace of its own (loopback only, with
// a multicast route on lo), so LCM's UDP multicast never reaches the
// external interface: tests and benchmarks that send over LCM re-execute
// themselves through `unshare -n` (needs root).
#pragma once

#include <string>

namespace heft {

// When `marker_env` is unset: sets it and re-executes this binary (argv)
// under `unshare -n sh -c 'ip link set lo up && ip route add 224.0.0.0/4
// dev lo && exec ...'`; it returns only if that is not possible, with the
// reason in *why. When `marker_env` is set (we are the re-executed
// process), returns at once with *why empty.
void ReexecInOwnNetworkNamespace(const char* marker_env, int argc, char** argv, std::string* why);

}  // namespace heft
