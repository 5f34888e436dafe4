// The BLAS library's own thread pool. libtorch's CPU matrix products run in
// the system BLAS (OpenBLAS, pthread build, on Debian), whose pool is not
// bounded by at::set_num_threads; its idle workers spin after every call,
// and on a 2-core machine they then take the cores from the env's MuJoCo
// threads. The learner runs small acting batches on one BLAS thread and the
// update on torch_threads (rma_learner.cc).
#pragma once

namespace heft {

// Sets the BLAS pool's thread count if the loaded BLAS has one (OpenBLAS's
// openblas_set_num_threads, found at run time); otherwise does nothing and
// logs that once. Returns false when no such BLAS is loaded. Not
// thread-safe: call it from the thread that runs the BLAS calls, never while
// another thread is inside BLAS.
bool SetBlasThreads(int threads);

// The loaded BLAS's thread count (openblas_get_num_threads), or 0 if none.
int BlasThreads();

}  // namespace heft
