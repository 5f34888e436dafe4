#include "heft/common/rng.h"

#include <gtest/gtest.h>

namespace heft {
namespace {

TEST(Rng, SameSeedAndStreamGiveTheSameSequence) {
  Rng a(42, 3), b(42, 3);
  for (int i = 0; i < 100; ++i) EXPECT_EQ(a.NextU64(), b.NextU64());
}

TEST(Rng, DifferentStreamsDiffer) {
  Rng a(42, 0), b(42, 1);
  int same = 0;
  for (int i = 0; i < 100; ++i) same += a.NextU64() == b.NextU64();
  EXPECT_EQ(same, 0);
}

TEST(Rng, UniformStaysInRangeWithTheRightMean) {
  Rng r(7, 0);
  double sum = 0;
  for (int i = 0; i < 20000; ++i) {
    const double u = r.Uniform(-2.0, 3.0);
    ASSERT_GE(u, -2.0);
    ASSERT_LT(u, 3.0);
    sum += u;
  }
  EXPECT_NEAR(sum / 20000, 0.5, 0.05);
  for (int i = 0; i < 1000; ++i) EXPECT_LT(r.UniformInt(3), 3u);
}

}  // namespace
}  // namespace heft

#include "heft/common/checksum.h"

namespace heft {
namespace {

TEST(Crc32, MatchesTheStandardCheckValue) {
  // The CRC-32 check value of "123456789" is 0xCBF43926.
  EXPECT_EQ(Crc32(std::string("123456789")), 0xCBF43926u);
  // Feeding in pieces gives the same result.
  const uint32_t first = Crc32("1234", 4);
  EXPECT_EQ(Crc32("56789", 5, first), 0xCBF43926u);
  EXPECT_EQ(Crc32(std::string()), 0u);
}

TEST(Crc64, MatchesTheStandardCheckValueAndSeesThroughACrc32Trailer) {
  // CRC-64/XZ check value of "123456789".
  EXPECT_EQ(Crc64(std::string("123456789")), 0x995DC9BBDF1939FAull);
  // In pieces, and across the 8-byte slices.
  const std::string text = "The quick brown fox jumps over the lazy dog, twice over.";
  for (size_t cut = 0; cut <= text.size(); ++cut) {
    ASSERT_EQ(Crc64(text.data() + cut, text.size() - cut, Crc64(text.data(), cut)), Crc64(text)) << cut;
  }
  EXPECT_EQ(Crc64(std::string()), 0u);
  // Two messages that each end in their own CRC-32 (as heft's checkpoints
  // do): their whole CRC-32s are the same residue, their CRC-64s are not.
  auto sealed = [](std::string m) {
    const uint32_t c = Crc32(m);
    for (int b = 0; b < 4; ++b) m.push_back(static_cast<char>((c >> (8 * b)) & 0xFF));
    return m;
  };
  const std::string a = sealed("policy weights A"), b = sealed("policy weights B");
  EXPECT_EQ(Crc32(a), Crc32(b));
  EXPECT_EQ(Crc32(a), 0x2144DF1Cu);
  EXPECT_NE(Crc64(a), Crc64(b));
}

}  // namespace
}  // namespace heft
