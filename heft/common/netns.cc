#include "heft/common/netns.h"

#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <vector>

namespace heft {

void ReexecInOwnNetworkNamespace(const char* marker_env, int argc, char** argv, std::string* why) {
  why->clear();
  if (std::getenv(marker_env) != nullptr) return;
  if (std::system("unshare -n true > /dev/null 2>&1") != 0) {
    *why = "cannot create a network namespace (unshare -n needs root)";
    return;
  }
  setenv(marker_env, "1", 1);
  // The binary's own path ("/proc/self/exe" would name sh inside sh).
  std::string self = std::filesystem::read_symlink("/proc/self/exe").string();
  std::vector<char*> args = {const_cast<char*>("unshare"), const_cast<char*>("-n"), const_cast<char*>("sh"),
                             const_cast<char*>("-c"),
                             const_cast<char*>("ip link set lo up && ip route add 224.0.0.0/4 dev lo && "
                                               "exec \"$0\" \"$@\""),
                             self.data()};
  for (int i = 1; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  execvp("unshare", args.data());
  unsetenv(marker_env);
  *why = "exec unshare failed";
}

}  // namespace heft
