// Helpers of the process tests: a child's key=value summary line, its whole
// log, and pumping an LCM endpoint until a condition holds.
#pragma once

#include <chrono>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <string>

#include "heft/transport/lcm_endpoint.h"
#include "tests/testing/key_values.h"

namespace heft::testing {

// The key=value pairs of the last line of `path` that starts with `prefix`.
inline std::map<std::string, std::string> SummaryLine(const std::string& path, const std::string& prefix) {
  std::ifstream in(path);
  std::string line, last;
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) == 0) last = line.substr(prefix.size());
  }
  return ParseKeyValues(last);
}

inline std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Handles LCM messages, `slice_s` at a time, until `done` holds or
// `seconds` have passed; returns done().
inline bool PumpUntil(LcmEndpoint& lcm, const std::function<bool()>& done, double seconds, double slice_s = 0.005) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!done() && std::chrono::steady_clock::now() < deadline) lcm.HandleFor(slice_s);
  return done();
}

}  // namespace heft::testing
