// Peer processes for tests: this test binary started again, running only
// the tests one filter names, with one environment variable telling them
// their role.
#pragma once

#include <spawn.h>
#include <sys/types.h>

#include <string>
#include <vector>

extern char** environ;

namespace heft::testing {

// Starts /proc/self/exe with --gtest_filter=`gtest_filter` and this
// process's environment, `variable`=`value` replacing any inherited one.
// Returns its pid, or -1 if it could not be started.
inline pid_t SpawnThisTestBinary(const std::string& gtest_filter, const std::string& variable,
                                 const std::string& value) {
  std::vector<std::string> env;
  for (char** e = environ; *e != nullptr; ++e) {
    if (std::string(*e).rfind(variable + "=", 0) != 0) env.emplace_back(*e);
  }
  env.push_back(variable + "=" + value);
  std::vector<char*> envp;
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  std::string exe = "/proc/self/exe", filter = "--gtest_filter=" + gtest_filter, brief = "--gtest_brief=1";
  char* argv[] = {exe.data(), filter.data(), brief.data(), nullptr};
  pid_t pid = -1;
  if (posix_spawn(&pid, exe.c_str(), nullptr, nullptr, argv, envp.data()) != 0) return -1;
  return pid;
}

}  // namespace heft::testing
