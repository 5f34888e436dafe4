#include "heft/common/mount_namespace.h"

#include <sys/mount.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <vector>

#include "heft/common/error.h"

namespace heft {

namespace {

// The re-executed process and the mount namespace it started from
// ("PID mnt:[N]"; unshare execs in place, so the pid stays). Children
// inherit the variable but not the pid: for them it does not hold.
constexpr const char* kStartedFromEnv = "HEFT_REEXECUTED_FROM_MOUNT_NAMESPACE";

std::string Marker(const std::string& ns) { return std::to_string(::getpid()) + " " + ns; }

// util-linux's, which unshares and execs in place (a wrapper that forked
// would change the pid the record names).
const char* UnshareBinary() { return ::access("/usr/bin/unshare", X_OK) == 0 ? "/usr/bin/unshare" : "unshare"; }

std::string ThisMountNamespace() {
  std::error_code ec;
  const auto link = std::filesystem::read_symlink("/proc/self/ns/mnt", ec);
  return ec ? std::string() : link.string();
}

}  // namespace

bool InOwnMountNamespace() {
  const char* marker = std::getenv(kStartedFromEnv);
  const std::string self = ThisMountNamespace();
  if (marker == nullptr || self.empty()) return false;
  const std::string m = marker;
  const size_t space = m.find(' ');
  return space != std::string::npos && m.substr(0, space) == std::to_string(::getpid()) &&
         m.substr(space + 1) != self;
}

void ReexecInOwnMountNamespace(int argc, char** argv, std::string* why) {
  why->clear();
  if (InOwnMountNamespace()) return;
  if (const char* marker = std::getenv(kStartedFromEnv);
      marker != nullptr && std::string(marker).rfind(std::to_string(::getpid()) + " ", 0) == 0) {
    *why = "re-executed under unshare -m, yet in the mount namespace it started from";
    return;
  }
  const std::string self_ns = ThisMountNamespace();
  if (self_ns.empty()) {
    *why = "cannot read /proc/self/ns/mnt";
    return;
  }
  if (std::system((std::string(UnshareBinary()) + " -m --propagation private true > /dev/null 2>&1").c_str()) != 0) {
    *why = "cannot create a mount namespace (unshare -m needs root)";
    return;
  }
  setenv(kStartedFromEnv, Marker(self_ns).c_str(), 1);
  std::string self = std::filesystem::read_symlink("/proc/self/exe").string();
  std::vector<char*> args = {const_cast<char*>(UnshareBinary()), const_cast<char*>("-m"),
                             const_cast<char*>("--propagation"), const_cast<char*>("private"), self.data()};
  for (int i = 1; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  execvp(args[0], args.data());
  unsetenv(kStartedFromEnv);
  *why = std::string("exec unshare failed: ") + std::strerror(errno);
}

void MountTmpfs(const std::string& path, uint64_t size_bytes) {
  if (!InOwnMountNamespace()) {
    ThrowError("{}: a tmpfs is mounted only in a mount namespace made for this process (ReexecInOwnMountNamespace: "
               "unshare -m, as root), so that it cannot outlive the process or show outside it",
               path);
  }
  std::error_code ec;
  std::filesystem::create_directories(path, ec);
  if (ec) ThrowError("{}: cannot create the mount point: {}", path, ec.message());
  const std::string options = "size=" + std::to_string(size_bytes) + ",mode=0755";
  if (::mount("tmpfs", path.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, options.c_str()) != 0) {
    ThrowError("{}: cannot mount a tmpfs ({}): {}", path, options, std::strerror(errno));
  }
}

void Unmount(const std::string& path) {
  if (::umount2(path.c_str(), MNT_DETACH) != 0) ThrowError("{}: cannot unmount: {}", path, std::strerror(errno));
}

}  // namespace heft
