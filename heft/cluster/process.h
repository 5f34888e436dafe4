// Child processes for `heft cluster up`, `heft bench cluster` and the
// integration tests: spawn a service binary with its output in a log file,
// signal it, wait for it with a bound.
#pragma once

#include <sys/types.h>

#include <string>
#include <vector>

namespace heft::cluster {

class ChildProcess {
 public:
  ChildProcess() = default;
  // Starts argv[0] (a path) with argv, stdout and stderr appended to
  // `log_path` (created with its folder), extra "NAME=VALUE" environment
  // entries added. Throws heft::Error if the binary does not exist or
  // fork/exec fails.
  static ChildProcess Spawn(const std::vector<std::string>& argv, const std::string& log_path,
                            const std::vector<std::string>& extra_env = {});
  ChildProcess(ChildProcess&& other) noexcept;
  ChildProcess& operator=(ChildProcess&& other) noexcept;
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;
  // Kills (SIGKILL) and reaps a child that is still running.
  ~ChildProcess();

  pid_t pid() const { return pid_; }
  const std::string& name() const { return name_; }
  const std::string& log_path() const { return log_path_; }
  bool running();
  void Signal(int signal);
  // Waits up to timeout_s; returns true if it exited (status in exit_status()).
  bool Wait(double timeout_s);
  // SIGTERM, wait up to grace_s, then SIGKILL.
  void Stop(double grace_s);
  // The wait status as "exit 0", "signal 9", or "running".
  std::string Describe() const;
  int exit_code() const;  // -1 unless it exited normally

 private:
  pid_t pid_ = -1;
  bool reaped_ = false;
  int status_ = 0;
  std::string name_, log_path_;
};

// The folder holding the running executable (build/bin), where the service
// binaries live.
std::string ExecutableDir();

// A service binary next to the running executable, or under
// HEFT_SOURCE_DIR/build/bin; throws heft::Error naming where it looked.
std::string ServiceBinary(const std::string& name);

}  // namespace heft::cluster
