#include "heft/rl/tensorboard_writer.h"

#include <unistd.h>

#include <array>
#include <chrono>
#include <filesystem>

#include "heft/common/error.h"
#include "heft/tensorboard.pb.h"

namespace heft {
namespace {

double WallTime() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

std::array<uint32_t, 256> MakeCrc32cTable() {
  std::array<uint32_t, 256> table{};
  for (uint32_t i = 0; i < 256; ++i) {
    uint32_t c = i;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0x82F63B78u ^ (c >> 1) : c >> 1;
    table[i] = c;
  }
  return table;
}

}  // namespace

uint32_t Crc32c(const void* data, size_t size) {
  static const std::array<uint32_t, 256> table = MakeCrc32cTable();
  const auto* p = static_cast<const uint8_t*>(data);
  uint32_t crc = ~0u;
  for (size_t i = 0; i < size; ++i) crc = table[(crc ^ p[i]) & 0xFF] ^ (crc >> 8);
  return ~crc;
}

uint32_t MaskedCrc32c(const void* data, size_t size) {
  // TFRecord: ((crc >> 15) | (crc << 17)) + 0xa282ead8.
  const uint32_t crc = Crc32c(data, size);
  return ((crc >> 15) | (crc << 17)) + 0xa282ead8u;
}

TensorBoardWriter::TensorBoardWriter(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) ThrowError("{}: cannot create the TensorBoard directory: {}", dir, ec.message());
  char host[64] = "localhost";
  gethostname(host, sizeof(host) - 1);
  path_ = fmt::format("{}/events.out.tfevents.{}.{}", dir, static_cast<long long>(WallTime()), host);
  out_.open(path_, std::ios::binary | std::ios::app);
  if (!out_) ThrowError("{}: cannot open for writing", path_);
  tensorboard::Event event;
  event.set_wall_time(WallTime());
  event.set_file_version("brain.Event:2");
  WriteRecord(event.SerializeAsString());
  Flush();
}

TensorBoardWriter::~TensorBoardWriter() { Flush(); }

void TensorBoardWriter::WriteRecord(const std::string& data) {
  // uint64 length, uint32 masked crc of length, data, uint32 masked crc of data.
  char header[12];
  const uint64_t length = data.size();
  for (int i = 0; i < 8; ++i) header[i] = static_cast<char>((length >> (8 * i)) & 0xFF);
  const uint32_t length_crc = MaskedCrc32c(header, 8);
  for (int i = 0; i < 4; ++i) header[8 + i] = static_cast<char>((length_crc >> (8 * i)) & 0xFF);
  out_.write(header, 12);
  out_.write(data.data(), static_cast<std::streamsize>(data.size()));
  const uint32_t data_crc = MaskedCrc32c(data.data(), data.size());
  char footer[4];
  for (int i = 0; i < 4; ++i) footer[i] = static_cast<char>((data_crc >> (8 * i)) & 0xFF);
  out_.write(footer, 4);
}

void TensorBoardWriter::Scalar(const std::string& tag, double value, int64_t step) {
  tensorboard::Event event;
  event.set_wall_time(WallTime());
  event.set_step(step);
  auto* v = event.mutable_summary()->add_value();
  v->set_tag(tag);
  v->set_simple_value(static_cast<float>(value));
  WriteRecord(event.SerializeAsString());
}

void TensorBoardWriter::Flush() { out_.flush(); }

}  // namespace heft
