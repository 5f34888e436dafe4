#include "heft/rl/tensorboard_writer.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "heft/tensorboard.pb.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

TEST(TensorBoard, Crc32cMatchesTheStandardCheckValue) {
  // CRC-32C of "123456789" is 0xE3069283.
  EXPECT_EQ(Crc32c("123456789", 9), 0xE3069283u);
}

TEST(TensorBoard, EventFileHoldsFramedScalarEvents) {
  testing::TempDir dir;
  std::string path;
  {
    TensorBoardWriter w(dir.File("tb"));
    w.Scalar("reward/survival", 2.5, 7);
    w.Scalar("loss/value", 0.125, 8);
    path = w.path();
  }
  std::ifstream in(path, std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  // Walk the TFRecord framing and check every CRC.
  size_t pos = 0;
  std::vector<tensorboard::Event> events;
  while (pos < bytes.size()) {
    ASSERT_LE(pos + 12, bytes.size());
    uint64_t len = 0;
    for (int i = 0; i < 8; ++i) len |= static_cast<uint64_t>(static_cast<uint8_t>(bytes[pos + i])) << (8 * i);
    uint32_t len_crc = 0, data_crc = 0;
    for (int i = 0; i < 4; ++i) len_crc |= static_cast<uint32_t>(static_cast<uint8_t>(bytes[pos + 8 + i])) << (8 * i);
    EXPECT_EQ(len_crc, MaskedCrc32c(bytes.data() + pos, 8));
    const char* data = bytes.data() + pos + 12;
    for (int i = 0; i < 4; ++i) data_crc |= static_cast<uint32_t>(static_cast<uint8_t>(data[len + i])) << (8 * i);
    EXPECT_EQ(data_crc, MaskedCrc32c(data, len));
    tensorboard::Event e;
    ASSERT_TRUE(e.ParseFromArray(data, static_cast<int>(len)));
    events.push_back(e);
    pos += 12 + len + 4;
  }
  ASSERT_EQ(events.size(), 3u);
  EXPECT_EQ(events[0].file_version(), "brain.Event:2");
  EXPECT_EQ(events[1].step(), 7);
  EXPECT_EQ(events[1].summary().value(0).tag(), "reward/survival");
  EXPECT_FLOAT_EQ(events[1].summary().value(0).simple_value(), 2.5f);
  EXPECT_EQ(events[2].summary().value(0).tag(), "loss/value");
}

}  // namespace
}  // namespace heft
