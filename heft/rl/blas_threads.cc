#include "heft/rl/blas_threads.h"

#include <dlfcn.h>

#include "heft/common/logging.h"

namespace heft {
namespace {

using SetFn = void (*)(int);
using GetFn = int (*)();

// Looked up once in the process's loaded libraries (libtorch pulls BLAS in).
struct BlasSymbols {
  SetFn set = nullptr;
  GetFn get = nullptr;
  BlasSymbols() {
    set = reinterpret_cast<SetFn>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
    get = reinterpret_cast<GetFn>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  }
};

BlasSymbols& Symbols() {
  static BlasSymbols symbols;
  return symbols;
}

}  // namespace

bool SetBlasThreads(int threads) {
  BlasSymbols& s = Symbols();
  if (s.set == nullptr) {
    static bool logged = false;
    if (!logged) {
      GetLogger("train")->info("no OpenBLAS loaded (openblas_set_num_threads not found): BLAS threads left as they are");
      logged = true;
    }
    return false;
  }
  if (threads < 1) threads = 1;
  // Skips the call when nothing changes (the learner sets it twice per step).
  if (s.get == nullptr || s.get() != threads) s.set(threads);
  return true;
}

int BlasThreads() {
  BlasSymbols& s = Symbols();
  return s.get == nullptr ? 0 : s.get();
}

}  // namespace heft
