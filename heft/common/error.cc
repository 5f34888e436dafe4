#include "heft/common/error.h"

#include <cstdio>
#include <cstdlib>

namespace heft::internal {

void CheckFailed(const char* condition, const char* file, int line,
                 const std::string& message) {
  std::fprintf(stderr, "heft: internal check failed at %s:%d: %s %s\n", file, line,
               condition, message.c_str());
  std::fflush(stderr);
  std::abort();
}

}  // namespace heft::internal
