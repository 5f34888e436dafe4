#include "heft/rl/gemv.h"

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <map>

#include <gtest/gtest.h>

#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/common/rng.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/deployable_policy.h"
#include "heft/rl/rma_learner.h"
#include "tests/testing/test_paths.h"

#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace heft {
namespace {

#if defined(__x86_64__)
__attribute__((target("f16c"))) uint16_t HardwareHalf(float f) { return _cvtss_sh(f, _MM_FROUND_TO_NEAREST_INT); }
#endif

float FromBits(uint32_t b) {
  float f;
  std::memcpy(&f, &b, 4);
  return f;
}

// Vectors worked out by hand from binary16's definition (1 sign, 5
// exponent bits with bias 15, 10 fraction bits).
TEST(Half, HandComputedValuesAndRoundingToNearestEven) {
  EXPECT_EQ(FloatToHalf(1.0f), 0x3C00);                    // 0 01111 0000000000
  EXPECT_EQ(FloatToHalf(-2.0f), 0xC000);                   // 1 10000 0000000000
  EXPECT_EQ(FloatToHalf(65504.0f), 0x7BFF);                // the largest finite half
  EXPECT_EQ(FloatToHalf(65520.0f), 0x7C00);                // halfway to 65536: rounds to infinity
  EXPECT_EQ(FloatToHalf(std::ldexp(1.0f, -24)), 0x0001);   // the smallest subnormal
  EXPECT_EQ(FloatToHalf(std::ldexp(1.0f, -25)), 0x0000);   // half of it: ties to even (zero)
  EXPECT_EQ(FloatToHalf(std::ldexp(3.0f, -25)), 0x0002);   // 1.5 ulp: ties to even (2)
  EXPECT_EQ(FloatToHalf(std::ldexp(1.0f, -14)), 0x0400);   // the smallest normal
  EXPECT_EQ(FloatToHalf(0.1f), 0x2E66);                    // 0.0999755859375
  EXPECT_EQ(FloatToHalf(1.0f + std::ldexp(1.0f, -11)), 0x3C00);       // tie between 1 and 1 + 2^-10: even
  EXPECT_EQ(FloatToHalf(1.0f + 3 * std::ldexp(1.0f, -11)), 0x3C02);   // tie between +1 and +2 ulp: even
  EXPECT_EQ(FloatToHalf(1.0f + std::ldexp(1.0f, -11) + std::ldexp(1.0f, -20)), 0x3C01);  // past the tie
  EXPECT_EQ(FloatToHalf(-0.0f), 0x8000);
  EXPECT_EQ(FloatToHalf(INFINITY), 0x7C00);
  EXPECT_EQ(FloatToHalf(NAN) & 0x7C00, 0x7C00);
  EXPECT_NE(FloatToHalf(NAN) & 0x03FF, 0);
  EXPECT_EQ(HalfToFloat(0x3555), FromBits(0x3EAAA000));  // 0.333251953125
  EXPECT_EQ(HalfToFloat(0x0001), std::ldexp(1.0f, -24));
  EXPECT_EQ(HalfToFloat(0x03FF), std::ldexp(1023.0f, -24));
  EXPECT_EQ(HalfToFloat(0xFBFF), -65504.0f);
}

TEST(Half, EveryHalfRoundTripsAndAgreesWithTheHardwareConversion) {
  for (uint32_t h = 0; h < 0x10000; ++h) {
    const float f = HalfToFloat(static_cast<uint16_t>(h));
    if (std::isnan(f)) continue;
    ASSERT_EQ(FloatToHalf(f), h) << std::hex << h;
  }
#if defined(__x86_64__)
  if (!CpuSupports(GemvKernel::kAvx2)) GTEST_SKIP() << "no F16C on this CPU: hardware cross-check skipped";
  // Every third float pattern from 2^-26 (under half the smallest subnormal)
  // to 2^17 (past the largest finite half), both signs: every rounding case
  // (subnormal, tie, carry into the exponent, overflow) many times over.
  for (uint32_t b = 0x32800000u; b < 0x48000000u; b += 3) {
    for (uint32_t sign : {0u, 0x80000000u}) {
      const float f = FromBits(b | sign);
      ASSERT_EQ(FloatToHalf(f), HardwareHalf(f)) << std::hex << (b | sign);
    }
  }
#endif
}

TEST(Gemv, SelectionHonoursTheVariableAndRefusesWhatTheCpuLacks) {
  ASSERT_EQ(setenv("HEFT_GEMV_KERNEL", "baseline", 1), 0);
  EXPECT_EQ(SelectGemvKernel(), GemvKernel::kBaseline);
  ASSERT_EQ(setenv("HEFT_GEMV_KERNEL", "avx3", 1), 0);
  EXPECT_NE(testing::ErrorOf([] { SelectGemvKernel(); }).find("HEFT_GEMV_KERNEL=avx3: expected baseline, avx2 or avx512"),
            std::string::npos);
  ASSERT_EQ(setenv("HEFT_GEMV_KERNEL", "avx512", 1), 0);
  if (CpuSupports(GemvKernel::kAvx512)) {
    EXPECT_EQ(SelectGemvKernel(), GemvKernel::kAvx512);
  } else {
    EXPECT_NE(testing::ErrorOf([] { SelectGemvKernel(); }).find("cannot run"), std::string::npos);
  }
  ASSERT_EQ(unsetenv("HEFT_GEMV_KERNEL"), 0);
  const GemvKernel widest = SelectGemvKernel();
  EXPECT_TRUE(CpuSupports(widest));
  if (CpuSupports(GemvKernel::kAvx512)) {
    EXPECT_EQ(widest, GemvKernel::kAvx512);
  }
}

// Every kernel the CPU has, every encoding, shapes with and without tails
// of 4 rows and 32 columns: y = W x + b of the rounded weights, in float32.
TEST(Gemv, EveryKernelAndEncodingComputesTheRoundedWeightsProduct) {
  Rng rng(5, 0);
  std::map<GemvKernel, int> checked;
  for (GemvKernel kernel : {GemvKernel::kBaseline, GemvKernel::kAvx2, GemvKernel::kAvx512}) {
    if (!CpuSupports(kernel)) continue;
    for (config::TensorEncoding enc : {config::FLOAT32, config::FLOAT16, config::INT8_ROW_SCALED}) {
      for (int rows : {1, 3, 4, 7, 64}) {
        for (int cols : {1, 5, 31, 32, 33, 100}) {
          HostTensor w;
          w.shape = {rows, cols};
          for (int i = 0; i < rows * cols; ++i) w.data.push_back(static_cast<float>(rng.Uniform(-0.5, 0.5)));
          QuantizeTensor("w", enc, &w);
          // NaN canaries past x's stride and y's rows: a kernel that reads or
          // writes past them shows.
          const int stride = GemvStride(cols);
          std::vector<float> b(rows), x(stride + 16, NAN), y(rows + 16, NAN);
          std::fill(x.begin(), x.begin() + stride, 0.0f);
          for (auto& v : b) v = static_cast<float>(rng.Uniform(-1, 1));
          for (int c = 0; c < cols; ++c) x[c] = static_cast<float>(rng.Uniform(-2, 2));
          const PackedMatrix m("w", kernel, enc, rows, cols, w.data.data(), w.row_scale);
          ASSERT_EQ(m.stride(), stride);
          m.Multiply(x.data(), b.data(), y.data());
          for (int r = rows; r < rows + 16; ++r) ASSERT_TRUE(std::isnan(y[r])) << "wrote past row " << rows;
          for (int r = 0; r < rows; ++r) {
            double want = b[r], mag = std::abs(b[r]);
            for (int c = 0; c < cols; ++c) {
              want += static_cast<double>(w.data[r * cols + c]) * x[c];
              mag += std::abs(static_cast<double>(w.data[r * cols + c]) * x[c]);
            }
            ASSERT_NEAR(y[r], want, 1e-6 * mag + 1e-7)
                << GemvKernelName(kernel) << " " << config::TensorEncoding_Name(enc) << " " << rows << "x" << cols
                << " row " << r;
          }
          ++checked[kernel];
        }
      }
    }
  }
  // 3 encodings x 5 x 6 shapes on every kernel this CPU has.
  EXPECT_EQ(checked[GemvKernel::kBaseline], 90);
  if (CpuSupports(GemvKernel::kAvx2)) {
    EXPECT_EQ(checked[GemvKernel::kAvx2], 90);
  }
  if (CpuSupports(GemvKernel::kAvx512)) {
    EXPECT_EQ(checked[GemvKernel::kAvx512], 90);
  }
}

TEST(Gemv, WeightsOffTheirEncodingsGridAreRefusedByName) {
  const float off_half = 1.0f + std::ldexp(1.0f, -12);  // between two binary16 values
  const std::vector<float> w = {0.5f, off_half};
  const std::string off =
      testing::ErrorOf([&] { PackedMatrix("layer.0.weight", GemvKernel::kBaseline, config::FLOAT16, 1, 2, w.data(), {}); });
  EXPECT_NE(off.find("matrix 'layer.0.weight': value 1.0002441 at [0, 1] is not a FLOAT16 value"), std::string::npos) << off;
  const std::vector<float> q = {0.5f, 0.25f};
  EXPECT_NE(testing::ErrorOf([&] { PackedMatrix("m", GemvKernel::kBaseline, config::INT8_ROW_SCALED, 1, 2, q.data(), {0.5f / 127}); })
                .find("not a INT8_ROW_SCALED value"),
            std::string::npos);
  EXPECT_NE(testing::ErrorOf([&] { PackedMatrix("m", GemvKernel::kBaseline, config::INT8_ROW_SCALED, 1, 2, q.data(), {}); })
                .find("0 row scales for 1 rows"),
            std::string::npos);
}

TEST(Checkpoint, Float16AndInt8TensorsAreStoredSmallAndReadBackExactly) {
  Rng rng(9, 0);
  Checkpoint c;
  for (auto enc : {config::FLOAT32, config::FLOAT16, config::INT8_ROW_SCALED}) {
    HostTensor t;
    t.shape = {16, 50};
    for (int i = 0; i < 800; ++i) t.data.push_back(static_cast<float>(rng.Uniform(-3, 3)));
    QuantizeTensor("t", enc, &t);
    c.tensors[config::TensorEncoding_Name(enc)] = t;
  }
  const std::string bytes = SerializeCheckpoint(c);
  // 800 values as 4 + 2 + 1 bytes, 16 row scales, names and framing.
  EXPECT_LT(bytes.size(), 800u * 7 + 16 * 4 + 200);
  const Checkpoint back = ParseCheckpoint(bytes, "mem");
  for (const auto& [name, t] : c.tensors) {
    const HostTensor& u = back.Get(name, "mem");
    EXPECT_EQ(u.encoding, t.encoding) << name;
    EXPECT_EQ(u.data, t.data) << name;
    EXPECT_EQ(u.row_scale, t.row_scale) << name;
  }
  // A tensor marked FLOAT16 whose values were not rounded is refused.
  Checkpoint bad;
  bad.tensors["x"].shape = {1};
  bad.tensors["x"].data = {0.1f};
  bad.tensors["x"].encoding = config::FLOAT16;
  EXPECT_NE(testing::ErrorOf([&] { SerializeCheckpoint(bad); }).find("tensor 'x' is marked FLOAT16 but value 0.1"),
            std::string::npos);
  HostTensor inf;
  inf.shape = {1};
  inf.data = {INFINITY};
  EXPECT_NE(testing::ErrorOf([&] { QuantizeTensor("inf", config::INT8_ROW_SCALED, &inf); }).find("tensor 'inf': a non-finite value"),
            std::string::npos);
}

// A small student + adapter exported at each precision: every kernel gives
// the same actions for one precision, fp16 stays within 1e-3 of fp32, and
// a header that disagrees with the stored weights is refused.
TEST(DeployablePolicy, ReducedPrecisionExportsLoadOnEveryKernelAndTheHeaderIsChecked) {
  LearnerDims dims;
  dims.teacher_obs = 40;
  dims.student_obs = 70;
  dims.privileged_obs = 20;
  dims.critic_obs = 50;
  dims.actions = 29;
  config::NetworkConfig net;
  for (int h : {96, 64, 48}) net.add_actor_hidden(h);
  net.add_critic_hidden(32);
  net.add_encoder_hidden(32);
  net.set_latent_dim(16);
  for (int h : {48, 40}) net.add_adapter_hidden(h);
  RmaLearner learner(net, config::PpoConfig(), dims, 1, 5, 1);
  learner.SetPhase(config::TrainConfig::ADAPTER);
  testing::TempDir dir;
  config::CheckpointManifest manifest;
  manifest.mutable_config()->mutable_network()->CopyFrom(net);
  std::map<config::TensorEncoding, std::string> files;
  for (auto enc : {config::FLOAT32, config::FLOAT16, config::INT8_ROW_SCALED}) {
    auto tensors = learner.ExportDeployable();
    config::CheckpointManifest m = manifest;
    QuantizeDeployable(enc, &m, &tensors);
    files[enc] = dir.File(std::string(PrecisionName(enc)) + ".policy");
    ExportDeployablePolicy(files[enc], m, tensors);
  }
  Rng rng(4, 0);
  std::vector<std::vector<float>> obs(20, std::vector<float>(70));
  for (auto& o : obs) {
    for (auto& v : o) v = static_cast<float>(rng.Uniform(-2, 2));
  }
  auto actions = [&](const std::string& path, GemvKernel kernel) {
    DeployablePolicy p = DeployablePolicy::Load(path, kernel);
    std::vector<float> out;
    std::vector<float> a(29);
    for (const auto& o : obs) {
      p.Act(o.data(), a.data());
      out.insert(out.end(), a.begin(), a.end());
    }
    return out;
  };
  auto max_diff = [](const std::vector<float>& x, const std::vector<float>& y) {
    double d = 0;
    for (size_t i = 0; i < x.size(); ++i) d = std::max(d, std::abs(static_cast<double>(x[i]) - y[i]));
    return d;
  };
  const auto fp32 = actions(files[config::FLOAT32], GemvKernel::kBaseline);
  for (auto enc : {config::FLOAT32, config::FLOAT16, config::INT8_ROW_SCALED}) {
    const auto base = actions(files[enc], GemvKernel::kBaseline);
    for (GemvKernel k : {GemvKernel::kAvx2, GemvKernel::kAvx512}) {
      if (!CpuSupports(k)) continue;
      EXPECT_LT(max_diff(actions(files[enc], k), base), 1e-5) << GemvKernelName(k) << " " << PrecisionName(enc);
    }
    const double err = max_diff(base, fp32);
    if (enc == config::FLOAT32) {
      EXPECT_EQ(err, 0.0);
    } else if (enc == config::FLOAT16) {
      EXPECT_GT(err, 0.0);  // the weights did change
      EXPECT_LT(err, 1e-3);
    } else {
      EXPECT_GT(err, 0.0);
    }
  }
  EXPECT_EQ(DeployablePolicy::Load(files[config::FLOAT16]).precision(), config::FLOAT16);
  // The fp16 file is smaller than the fp32 one.
  EXPECT_LT(std::filesystem::file_size(files[config::FLOAT16]), 0.6 * std::filesystem::file_size(files[config::FLOAT32]));

  // A header that says FLOAT16 over float32 weights is refused.
  Checkpoint lie = ReadCheckpoint(files[config::FLOAT32]);
  lie.manifest.set_deploy_weights(config::FLOAT16);
  WriteCheckpoint(dir.File("lie.policy"), lie);
  const std::string err = testing::ErrorOf([&] { DeployablePolicy::Load(dir.File("lie.policy")); });
  EXPECT_NE(err.find("lie.policy: tensor 'student_actor.0.weight' is stored as FLOAT32, but the header's deploy_weights "
                     "is FLOAT16"),
            std::string::npos)
      << err;
  // fp16 weights under a header without deploy_weights are refused too.
  Checkpoint unmarked = ReadCheckpoint(files[config::FLOAT16]);
  unmarked.manifest.clear_deploy_weights();
  WriteCheckpoint(dir.File("unmarked.policy"), unmarked);
  const std::string err2 = testing::ErrorOf([&] { DeployablePolicy::Load(dir.File("unmarked.policy")); });
  EXPECT_NE(err2.find("is stored as FLOAT16, but the header's deploy_weights is FLOAT32 (absent: FLOAT32)"),
            std::string::npos)
      << err2;
  // A float16 bias is refused by name.
  Checkpoint bias = ReadCheckpoint(files[config::FLOAT32]);
  QuantizeTensor("student_actor.0.bias", config::FLOAT16, &bias.tensors["student_actor.0.bias"]);
  WriteCheckpoint(dir.File("bias.policy"), bias);
  EXPECT_NE(testing::ErrorOf([&] { DeployablePolicy::Load(dir.File("bias.policy")); })
                .find("tensor 'student_actor.0.bias' is stored as FLOAT16; biases stay FLOAT32"),
            std::string::npos);
  EXPECT_NE(testing::ErrorOf([] { ParsePrecision("bf16", "--precision"); }).find("--precision 'bf16': expected fp32, fp16 or int8"),
            std::string::npos);
}

// Small matrices (under 1/4 of their network's largest) stay float32 at any
// precision, and the loader holds an export to that rule.
TEST(DeployablePolicy, SmallMatricesStayFloat32AndTheLoaderChecksTheRule) {
  std::map<std::string, HostTensor> t;
  auto add = [&](const std::string& name, int64_t rows, int64_t cols) {
    t[name].shape = {rows, cols};
    t[name].data.assign(rows * cols, 0.25f);
  };
  add("student_actor.0.weight", 100, 100);  // 10,000: the largest
  add("student_actor.2.weight", 24, 100);   // 2,400: x 4 = 9,600 < 10,000, float32
  add("student_actor.4.weight", 26, 100);   // 2,600: x 4 = 10,400 >= 10,000, quantized
  add("adapter.0.weight", 10, 10);          // the adapter's own largest
  add("student_norm.mean", 100, 1);
  EXPECT_EQ(DeployedEncoding(t, "student_actor.0.weight", config::FLOAT16), config::FLOAT16);
  EXPECT_EQ(DeployedEncoding(t, "student_actor.2.weight", config::FLOAT16), config::FLOAT32);
  EXPECT_EQ(DeployedEncoding(t, "student_actor.4.weight", config::INT8_ROW_SCALED), config::INT8_ROW_SCALED);
  EXPECT_EQ(DeployedEncoding(t, "adapter.0.weight", config::FLOAT16), config::FLOAT16);
  EXPECT_EQ(DeployedEncoding(t, "student_norm.mean", config::FLOAT16), config::FLOAT32);
  config::CheckpointManifest m;
  QuantizeDeployable(config::FLOAT16, &m, &t);
  EXPECT_EQ(m.deploy_weights(), config::FLOAT16);
  EXPECT_EQ(t["student_actor.0.weight"].encoding, config::FLOAT16);
  EXPECT_EQ(t["student_actor.2.weight"].encoding, config::FLOAT32);
  EXPECT_EQ(t["student_norm.mean"].encoding, config::FLOAT32);

  // A real funnel export: its last layer stays float32, and an export whose
  // last layer was rounded anyway is refused by name.
  LearnerDims dims;
  dims.teacher_obs = 10;
  dims.student_obs = 200;
  dims.privileged_obs = 5;
  dims.critic_obs = 15;
  dims.actions = 7;
  config::NetworkConfig net;
  for (int h : {128, 16}) net.add_actor_hidden(h);
  net.add_critic_hidden(16);
  net.add_encoder_hidden(16);
  net.set_latent_dim(4);
  for (int h : {32}) net.add_adapter_hidden(h);
  RmaLearner learner(net, config::PpoConfig(), dims, 1, 5, 1);
  learner.SetPhase(config::TrainConfig::ADAPTER);
  auto tensors = learner.ExportDeployable();
  config::CheckpointManifest manifest;
  manifest.mutable_config()->mutable_network()->CopyFrom(net);
  QuantizeDeployable(config::FLOAT16, &manifest, &tensors);
  EXPECT_EQ(tensors["student_actor.0.weight"].encoding, config::FLOAT16);  // 128 x 204: 26,112
  EXPECT_EQ(tensors["student_actor.2.weight"].encoding, config::FLOAT32);  // 16 x 128: 2,048 x 4 < 26,112
  EXPECT_EQ(tensors["student_actor.4.weight"].encoding, config::FLOAT32);  // 7 x 16
  testing::TempDir dir;
  ExportDeployablePolicy(dir.File("ok.policy"), manifest, tensors);
  EXPECT_EQ(DeployablePolicy::Load(dir.File("ok.policy")).precision(), config::FLOAT16);
  // The largest matrix of a network must carry the header's encoding; the
  // others may be that or FLOAT32 (the file's per-tensor encoding is the
  // record, so a later change of the size rule keeps old exports loading).
  QuantizeTensor("student_actor.4.weight", config::FLOAT16, &tensors["student_actor.4.weight"]);
  ExportDeployablePolicy(dir.File("rounded.policy"), manifest, tensors);
  EXPECT_EQ(DeployablePolicy::Load(dir.File("rounded.policy")).precision(), config::FLOAT16);
  QuantizeTensor("student_actor.0.weight", config::FLOAT32, &tensors["student_actor.0.weight"]);
  ExportDeployablePolicy(dir.File("wide.policy"), manifest, tensors);
  const std::string err = testing::ErrorOf([&] { DeployablePolicy::Load(dir.File("wide.policy")); });
  EXPECT_NE(err.find("tensor 'student_actor.0.weight' is stored as FLOAT32, but the header's deploy_weights is FLOAT16"),
            std::string::npos)
      << err;
}

// Stored row scales must be finite and positive; a row_scale on a tensor of
// another encoding is refused; a row too small for a normal scale is zeros.
TEST(Checkpoint, BadRowScalesAreRefusedByField) {
  Checkpoint c;
  c.tensors["q"].shape = {2, 3};
  c.tensors["q"].data = {1, -2, 3, 0.5f, 0.25f, -0.5f};
  QuantizeTensor("q", config::INT8_ROW_SCALED, &c.tensors["q"]);
  std::string bytes = SerializeCheckpoint(c);
  ASSERT_NO_THROW(ParseCheckpoint(bytes, "mem"));
  // Patch row 1's scale (0.5 / 127) to 0 and re-seal the CRC.
  const float scale = 0.5f / 127.0f, zero = 0.0f;
  const std::string pattern(reinterpret_cast<const char*>(&scale), 4);
  const size_t at = bytes.find(pattern);
  ASSERT_NE(at, std::string::npos);
  bytes.replace(at, 4, std::string(reinterpret_cast<const char*>(&zero), 4));
  const uint32_t crc = Crc32(bytes.data(), bytes.size() - 4);
  for (int i = 0; i < 4; ++i) bytes[bytes.size() - 4 + i] = static_cast<char>((crc >> (8 * i)) & 0xFF);
  EXPECT_NE(testing::ErrorOf([&] { ParseCheckpoint(bytes, "mem"); })
                .find("mem: tensor 'q' field row_scale[1]: 0 (expected a finite scale > 0)"),
            std::string::npos);
  Checkpoint stray;
  stray.tensors["f"].shape = {1};
  stray.tensors["f"].data = {1.0f};
  stray.tensors["f"].row_scale = {2.0f};
  EXPECT_NE(testing::ErrorOf([&] { ParseCheckpoint(SerializeCheckpoint(stray), "mem"); })
                .find("tensor 'f' is FLOAT32 but has 1 row_scale values"),
            std::string::npos);
  HostTensor tiny;
  tiny.shape = {2, 2};
  tiny.data = {1e-40f, 0.0f, 0.5f, 0.25f};
  QuantizeTensor("tiny", config::INT8_ROW_SCALED, &tiny);
  EXPECT_EQ(tiny.data[0], 0.0f);
  EXPECT_EQ(tiny.row_scale[0], 1.0f);
  Checkpoint t;
  t.tensors["tiny"] = tiny;
  EXPECT_EQ(ParseCheckpoint(SerializeCheckpoint(t), "mem").Get("tiny", "mem").data, tiny.data);
}

}  // namespace
}  // namespace heft
