// Batch-1 matrix-vector products for the deployable policy, with the
// kernel picked at run time from the CPU's features: the robot PC is not
// ours to choose, so the default (portable) build carries every kernel and
// uses the widest the CPU has.
//
//   baseline  SSE2 (any x86-64, or any other CPU): Eigen, float32 weights;
//             float16 and int8 weights are widened to float32 at packing
//             (same values, no bandwidth saving)
//   avx2      AVX2 + FMA + F16C: float32, float16 (hardware conversion) and
//             int8 (per-row scales) weights, float32 accumulation
//   avx512    AVX-512F: the same, 16 lanes
//
// At batch 1 every product reads its whole matrix once, so the time is the
// weight bytes over the memory (or cache) bandwidth: float16 halves the
// bytes, int8 quarters them.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "heft/train.pb.h"

namespace heft {

enum class GemvKernel { kBaseline = 0, kAvx2 = 1, kAvx512 = 2 };

// "baseline", "avx2", "avx512".
const char* GemvKernelName(GemvKernel kernel);

// Whether this CPU can run `kernel` (baseline: always).
bool CpuSupports(GemvKernel kernel);

// The widest kernel this CPU supports, or the one HEFT_GEMV_KERNEL names
// (baseline, avx2 or avx512; for tests and benchmarks). Throws heft::Error
// naming the variable and value if it is unknown or this CPU lacks it.
GemvKernel SelectGemvKernel();

// Rows of a PackedMatrix are padded with zeros to a multiple of this many
// columns, so kernels have no tails.
constexpr int kGemvColumnPad = 32;
// `n` rounded up to kGemvColumnPad: a PackedMatrix's stride for n columns.
constexpr int GemvStride(int n) { return (n + kGemvColumnPad - 1) / kGemvColumnPad * kGemvColumnPad; }

// A weight matrix [rows][cols] packed for one kernel, rows padded to
// GemvStride(cols) (`stride`); the input vector must hold `stride` values,
// the padding zero.
class PackedMatrix {
 public:
  PackedMatrix() = default;
  // `weights` row-major [rows][cols], already on `encoding`'s grid
  // (QuantizeTensor); `row_scale` one value per row for INT8_ROW_SCALED.
  // Throws heft::Error naming `name` if a value is off the grid.
  PackedMatrix(const std::string& name, GemvKernel kernel, config::TensorEncoding encoding, int rows, int cols,
               const float* weights, const std::vector<float>& row_scale);

  int rows() const { return rows_; }
  int cols() const { return cols_; }
  int stride() const { return stride_; }
  GemvKernel kernel() const { return kernel_; }
  config::TensorEncoding encoding() const { return encoding_; }
  // Weight bytes one product reads.
  size_t weight_bytes() const;

  // y = W x + b; x holds stride() values (zeros past cols()), y rows().
  void Multiply(const float* x, const float* bias, float* y) const;
  // Reads one value of every cache line of the weights (so the next
  // Multiply finds them in cache); returns their sum so the reads stay.
  float Touch() const;

 private:
  GemvKernel kernel_ = GemvKernel::kBaseline;
  config::TensorEncoding encoding_ = config::FLOAT32;
  // The storage the kernel reads: f32_ for FLOAT32 (and every encoding on
  // the baseline kernel), f16_ for FLOAT16, i8_ + scale_ for int8.
  config::TensorEncoding stored_ = config::FLOAT32;
  int rows_ = 0, cols_ = 0, stride_ = 0;
  std::vector<float> f32_;
  std::vector<uint16_t> f16_;
  std::vector<int8_t> i8_;
  std::vector<float> scale_;
};

}  // namespace heft
