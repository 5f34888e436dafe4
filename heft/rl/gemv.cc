#include "heft/rl/gemv.h"

#include <cmath>
#include <cstdlib>
#include <cstring>

#include <Eigen/Core>

#include "heft/common/error.h"
#include "heft/rl/checkpoint.h"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define HEFT_GEMV_X86 1
#endif

namespace heft {
namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

#ifdef HEFT_GEMV_X86

// GCC 12's avx512fintrin.h reads an intentionally undefined register in
// _mm512_reduce_add_ps and the conversions (a known false positive).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

// Four rows at a time share each load of x; two accumulators a row.
#define HEFT_AVX2 __attribute__((target("avx2,fma,f16c")))
#define HEFT_AVX512 __attribute__((target("avx512f")))

HEFT_AVX2 inline float Sum8(__m256 v) {
  const __m128 s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
  const __m128 t = _mm_add_ps(s, _mm_movehl_ps(s, s));
  return _mm_cvtss_f32(_mm_add_ss(t, _mm_shuffle_ps(t, t, 1)));
}

// Loaders: 8 (AVX2) or 16 (AVX-512) weights from element `c` of a row, as float32.
HEFT_AVX2 inline __m256 Load8(const float* w) { return _mm256_loadu_ps(w); }
HEFT_AVX2 inline __m256 Load8(const uint16_t* w) {
  return _mm256_cvtph_ps(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w)));
}
HEFT_AVX2 inline __m256 Load8(const int8_t* w) {
  return _mm256_cvtepi32_ps(_mm256_cvtepi8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(w))));
}
HEFT_AVX512 inline __m512 Load16(const float* w) { return _mm512_loadu_ps(w); }
HEFT_AVX512 inline __m512 Load16(const uint16_t* w) {
  return _mm512_cvtph_ps(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w)));
}
HEFT_AVX512 inline __m512 Load16(const int8_t* w) {
  return _mm512_cvtepi32_ps(_mm512_cvtepi8_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(w))));
}

// y[r] = scale[r] * (W x)[r] + b[r] (scale null: 1).
template <typename T>
HEFT_AVX2 void GemvAvx2(const T* w, int rows, int stride, const float* x, const float* scale, const float* b,
                        float* y) {
  int r = 0;
  for (; r + 4 <= rows; r += 4) {
    const T* w0 = w + static_cast<size_t>(r) * stride;
    const T* w1 = w0 + stride;
    const T* w2 = w1 + stride;
    const T* w3 = w2 + stride;
    __m256 a0 = _mm256_setzero_ps(), a1 = a0, a2 = a0, a3 = a0, c0 = a0, c1 = a0, c2 = a0, c3 = a0;
    for (int c = 0; c < stride; c += 16) {
      const __m256 x0 = _mm256_loadu_ps(x + c), x1 = _mm256_loadu_ps(x + c + 8);
      a0 = _mm256_fmadd_ps(Load8(w0 + c), x0, a0);
      a1 = _mm256_fmadd_ps(Load8(w1 + c), x0, a1);
      a2 = _mm256_fmadd_ps(Load8(w2 + c), x0, a2);
      a3 = _mm256_fmadd_ps(Load8(w3 + c), x0, a3);
      c0 = _mm256_fmadd_ps(Load8(w0 + c + 8), x1, c0);
      c1 = _mm256_fmadd_ps(Load8(w1 + c + 8), x1, c1);
      c2 = _mm256_fmadd_ps(Load8(w2 + c + 8), x1, c2);
      c3 = _mm256_fmadd_ps(Load8(w3 + c + 8), x1, c3);
    }
    const float s[4] = {Sum8(_mm256_add_ps(a0, c0)), Sum8(_mm256_add_ps(a1, c1)), Sum8(_mm256_add_ps(a2, c2)),
                        Sum8(_mm256_add_ps(a3, c3))};
    for (int i = 0; i < 4; ++i) y[r + i] = (scale ? scale[r + i] * s[i] : s[i]) + b[r + i];
  }
  for (; r < rows; ++r) {
    const T* wr = w + static_cast<size_t>(r) * stride;
    __m256 a = _mm256_setzero_ps();
    for (int c = 0; c < stride; c += 8) a = _mm256_fmadd_ps(Load8(wr + c), _mm256_loadu_ps(x + c), a);
    const float s = Sum8(a);
    y[r] = (scale ? scale[r] * s : s) + b[r];
  }
}

template <typename T>
HEFT_AVX512 void GemvAvx512(const T* w, int rows, int stride, const float* x, const float* scale, const float* b,
                            float* y) {
  int r = 0;
  for (; r + 4 <= rows; r += 4) {
    const T* w0 = w + static_cast<size_t>(r) * stride;
    const T* w1 = w0 + stride;
    const T* w2 = w1 + stride;
    const T* w3 = w2 + stride;
    __m512 a0 = _mm512_setzero_ps(), a1 = a0, a2 = a0, a3 = a0, c0 = a0, c1 = a0, c2 = a0, c3 = a0;
    for (int c = 0; c < stride; c += 32) {
      const __m512 x0 = _mm512_loadu_ps(x + c), x1 = _mm512_loadu_ps(x + c + 16);
      a0 = _mm512_fmadd_ps(Load16(w0 + c), x0, a0);
      a1 = _mm512_fmadd_ps(Load16(w1 + c), x0, a1);
      a2 = _mm512_fmadd_ps(Load16(w2 + c), x0, a2);
      a3 = _mm512_fmadd_ps(Load16(w3 + c), x0, a3);
      c0 = _mm512_fmadd_ps(Load16(w0 + c + 16), x1, c0);
      c1 = _mm512_fmadd_ps(Load16(w1 + c + 16), x1, c1);
      c2 = _mm512_fmadd_ps(Load16(w2 + c + 16), x1, c2);
      c3 = _mm512_fmadd_ps(Load16(w3 + c + 16), x1, c3);
    }
    const float s[4] = {_mm512_reduce_add_ps(_mm512_add_ps(a0, c0)), _mm512_reduce_add_ps(_mm512_add_ps(a1, c1)),
                        _mm512_reduce_add_ps(_mm512_add_ps(a2, c2)), _mm512_reduce_add_ps(_mm512_add_ps(a3, c3))};
    for (int i = 0; i < 4; ++i) y[r + i] = (scale ? scale[r + i] * s[i] : s[i]) + b[r + i];
  }
  for (; r < rows; ++r) {
    const T* wr = w + static_cast<size_t>(r) * stride;
    __m512 a = _mm512_setzero_ps();
    for (int c = 0; c < stride; c += 16) a = _mm512_fmadd_ps(Load16(wr + c), _mm512_loadu_ps(x + c), a);
    const float s = _mm512_reduce_add_ps(a);
    y[r] = (scale ? scale[r] * s : s) + b[r];
  }
}

#pragma GCC diagnostic pop

#endif  // HEFT_GEMV_X86

}  // namespace

const char* GemvKernelName(GemvKernel kernel) {
  switch (kernel) {
    case GemvKernel::kBaseline: return "baseline";
    case GemvKernel::kAvx2: return "avx2";
    case GemvKernel::kAvx512: return "avx512";
  }
  return "unknown";
}

bool CpuSupports(GemvKernel kernel) {
  if (kernel == GemvKernel::kBaseline) return true;
#ifdef HEFT_GEMV_X86
  __builtin_cpu_init();
  const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") && __builtin_cpu_supports("f16c");
  if (kernel == GemvKernel::kAvx2) return avx2;
  if (kernel == GemvKernel::kAvx512) return avx2 && __builtin_cpu_supports("avx512f");
#endif
  return false;
}

GemvKernel SelectGemvKernel() {
  const char* forced = std::getenv("HEFT_GEMV_KERNEL");
  if (forced != nullptr && forced[0] != '\0') {
    for (GemvKernel k : {GemvKernel::kBaseline, GemvKernel::kAvx2, GemvKernel::kAvx512}) {
      if (std::strcmp(forced, GemvKernelName(k)) != 0) continue;
      if (!CpuSupports(k)) ThrowError("HEFT_GEMV_KERNEL={}: this CPU cannot run that kernel", forced);
      return k;
    }
    ThrowError("HEFT_GEMV_KERNEL={}: expected baseline, avx2 or avx512", forced);
  }
  for (GemvKernel k : {GemvKernel::kAvx512, GemvKernel::kAvx2}) {
    if (CpuSupports(k)) return k;
  }
  return GemvKernel::kBaseline;
}

PackedMatrix::PackedMatrix(const std::string& name, GemvKernel kernel, config::TensorEncoding encoding, int rows,
                           int cols, const float* weights, const std::vector<float>& row_scale)
    : kernel_(kernel), encoding_(encoding), rows_(rows), cols_(cols) {
  if (rows <= 0 || cols <= 0) ThrowError("matrix '{}': {} x {} is empty", name, rows, cols);
  if (!CpuSupports(kernel)) ThrowError("matrix '{}': this CPU cannot run the {} kernel", name, GemvKernelName(kernel));
  stride_ = GemvStride(cols);
  const size_t n = static_cast<size_t>(rows) * stride_;
  if (encoding == config::INT8_ROW_SCALED && static_cast<int>(row_scale.size()) != rows) {
    ThrowError("matrix '{}': {} row scales for {} rows", name, row_scale.size(), rows);
  }
  // The values must be on the encoding's grid (they were rounded at export).
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const float v = weights[static_cast<size_t>(r) * cols + c];
      const float scale = encoding == config::INT8_ROW_SCALED ? row_scale[r] : 1.0f;
      if (!std::isfinite(v) || !OnEncodingGrid(encoding, v, scale)) {
        ThrowError("matrix '{}': value {} at [{}, {}] is not a {} value", name, v, r, c,
                   config::TensorEncoding_Name(encoding));
      }
    }
  }
  // The baseline kernel reads float32 whatever the encoding (same values).
  stored_ = kernel == GemvKernel::kBaseline ? config::FLOAT32 : encoding;
  auto at = [&](int r, int c) { return weights[static_cast<size_t>(r) * cols + c]; };
  if (stored_ == config::FLOAT32) {
    f32_.assign(n, 0.0f);
    for (int r = 0; r < rows; ++r) {
      std::memcpy(f32_.data() + static_cast<size_t>(r) * stride_, weights + static_cast<size_t>(r) * cols,
                  cols * sizeof(float));
    }
  } else if (stored_ == config::FLOAT16) {
    f16_.assign(n, 0);
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) f16_[static_cast<size_t>(r) * stride_ + c] = FloatToHalf(at(r, c));
    }
  } else {
    i8_.assign(n, 0);
    scale_ = row_scale;
    for (int r = 0; r < rows; ++r) {
      for (int c = 0; c < cols; ++c) {
        i8_[static_cast<size_t>(r) * stride_ + c] = static_cast<int8_t>(std::nearbyint(at(r, c) / row_scale[r]));
      }
    }
  }
}

float PackedMatrix::Touch() const {
  float sum = 0;
  auto touch = [&](const auto& v, size_t per_line) {
    for (size_t i = 0; i < v.size(); i += per_line) sum += static_cast<float>(v[i]);
  };
  touch(f32_, 16);
  touch(f16_, 32);
  touch(i8_, 64);
  return sum;
}

size_t PackedMatrix::weight_bytes() const {
  return f32_.size() * sizeof(float) + f16_.size() * sizeof(uint16_t) + i8_.size() + scale_.size() * sizeof(float);
}

void PackedMatrix::Multiply(const float* x, const float* bias, float* y) const {
#ifdef HEFT_GEMV_X86
  if (kernel_ == GemvKernel::kAvx2) {
    if (stored_ == config::FLOAT32) return GemvAvx2(f32_.data(), rows_, stride_, x, nullptr, bias, y);
    if (stored_ == config::FLOAT16) return GemvAvx2(f16_.data(), rows_, stride_, x, nullptr, bias, y);
    return GemvAvx2(i8_.data(), rows_, stride_, x, scale_.data(), bias, y);
  }
  if (kernel_ == GemvKernel::kAvx512) {
    if (stored_ == config::FLOAT32) return GemvAvx512(f32_.data(), rows_, stride_, x, nullptr, bias, y);
    if (stored_ == config::FLOAT16) return GemvAvx512(f16_.data(), rows_, stride_, x, nullptr, bias, y);
    return GemvAvx512(i8_.data(), rows_, stride_, x, scale_.data(), bias, y);
  }
#endif
  // Baseline: Eigen over the padded float32 rows.
  Eigen::Map<const RowMatrix> w(f32_.data(), rows_, stride_);
  Eigen::Map<const Eigen::VectorXf> xv(x, stride_);
  Eigen::Map<Eigen::VectorXf> yv(y, rows_);
  yv.noalias() = w * xv;
  yv += Eigen::Map<const Eigen::VectorXf>(bias, rows_);
}

}  // namespace heft
