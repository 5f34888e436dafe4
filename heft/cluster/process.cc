#include "heft/cluster/process.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <thread>

#include "heft/common/error.h"
#include "heft/common/paths.h"

extern char** environ;

namespace heft::cluster {
namespace fs = std::filesystem;

ChildProcess ChildProcess::Spawn(const std::vector<std::string>& argv, const std::string& log_path,
                                 const std::vector<std::string>& extra_env) {
  HEFT_CHECK(!argv.empty());
  if (argv[0].find('/') != std::string::npos && !fs::exists(argv[0])) ThrowError("{}: no such binary", argv[0]);
  if (fs::path(log_path).has_parent_path()) fs::create_directories(fs::path(log_path).parent_path());
  const int log_fd = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (log_fd < 0) ThrowError("{}: cannot open log ({})", log_path, std::strerror(errno));
  // Everything the child needs is built before fork (no allocation after).
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  std::vector<std::string> env_strings;
  for (char** e = environ; *e != nullptr; ++e) {
    const std::string entry = *e;
    bool replaced = false;
    for (const auto& x : extra_env) replaced |= entry.substr(0, entry.find('=') + 1) == x.substr(0, x.find('=') + 1);
    if (!replaced) env_strings.push_back(entry);
  }
  for (const auto& x : extra_env) env_strings.push_back(x);
  std::vector<char*> envp;
  for (auto& e : env_strings) envp.push_back(e.data());
  envp.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid < 0) {
    ::close(log_fd);
    ThrowError("{}: fork failed ({})", argv[0], std::strerror(errno));
  }
  if (pid == 0) {
    ::dup2(log_fd, STDOUT_FILENO);
    ::dup2(log_fd, STDERR_FILENO);
    ::setpgid(0, 0);  // its own group: a terminal's Ctrl-C reaches the supervisor only
    ::execve(args[0], args.data(), envp.data());
    if (argv[0].find('/') == std::string::npos) ::execvpe(args[0], args.data(), envp.data());
    const char msg[] = "exec failed\n";
    (void)!::write(STDERR_FILENO, msg, sizeof(msg) - 1);
    ::_exit(127);
  }
  ::close(log_fd);
  ChildProcess p;
  p.pid_ = pid;
  p.name_ = fs::path(argv[0]).filename().string();
  p.log_path_ = log_path;
  return p;
}

ChildProcess::ChildProcess(ChildProcess&& o) noexcept { *this = std::move(o); }

ChildProcess& ChildProcess::operator=(ChildProcess&& o) noexcept {
  if (this != &o) {
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status_, 0);
    }
    pid_ = o.pid_;
    reaped_ = o.reaped_;
    status_ = o.status_;
    name_ = std::move(o.name_);
    log_path_ = std::move(o.log_path_);
    o.pid_ = -1;
    o.reaped_ = true;
  }
  return *this;
}

ChildProcess::~ChildProcess() {
  if (pid_ > 0 && !reaped_) {
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, &status_, 0);
  }
}

bool ChildProcess::running() {
  if (pid_ <= 0 || reaped_) return false;
  const pid_t r = ::waitpid(pid_, &status_, WNOHANG);
  if (r == pid_) reaped_ = true;
  return !reaped_;
}

void ChildProcess::Signal(int signal) {
  if (running()) ::kill(pid_, signal);
}

bool ChildProcess::Wait(double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (running()) {
    if (std::chrono::steady_clock::now() >= deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return true;
}

void ChildProcess::Stop(double grace_s) {
  Signal(SIGTERM);
  if (!Wait(grace_s)) {
    Signal(SIGKILL);
    Wait(5.0);
  }
}

std::string ChildProcess::Describe() const {
  if (!reaped_) return "running";
  if (WIFEXITED(status_)) return "exit " + std::to_string(WEXITSTATUS(status_));
  if (WIFSIGNALED(status_)) return "signal " + std::to_string(WTERMSIG(status_));
  return "stopped";
}

int ChildProcess::exit_code() const { return reaped_ && WIFEXITED(status_) ? WEXITSTATUS(status_) : -1; }

std::string ExecutableDir() {
  std::error_code ec;
  const auto self = fs::read_symlink("/proc/self/exe", ec);
  return ec ? "." : self.parent_path().string();
}

std::string ServiceBinary(const std::string& name) {
  const std::vector<std::string> candidates = {(fs::path(ExecutableDir()) / name).string(),
                                               (fs::path(SourceDir()) / "build" / "bin" / name).string()};
  for (const auto& c : candidates) {
    if (fs::exists(c)) return c;
  }
  ThrowError("service binary '{}' not found (looked in {} and {}); build it with scripts/build", name, candidates[0],
             candidates[1]);
}

}  // namespace heft::cluster
