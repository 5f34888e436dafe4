#include "heft/rl/blas_threads.h"

#include <dlfcn.h>

namespace heft {
namespace {

using SetFn = void (*)(int);
using GetFn = int (*)();

// Looked up once in the process's loaded libraries (libtorch pulls BLAS in).
struct BlasSymbols {
  SetFn set = nullptr;
  GetFn get = nullptr;
  int current = -1;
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
  if (s.set == nullptr) return false;
  if (threads < 1) threads = 1;
  // Skips the call when nothing changes (the learner sets it twice per step).
  if (s.current != threads) {
    s.set(threads);
    s.current = threads;
  }
  return true;
}

int BlasThreads() {
  BlasSymbols& s = Symbols();
  return s.get == nullptr ? 0 : s.get();
}

}  // namespace heft
