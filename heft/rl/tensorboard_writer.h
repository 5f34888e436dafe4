// Writes real TensorBoard event files (TFRecord framing with masked
// CRC-32C, tensorflow.Event protos with scalar summaries), readable by
// `tensorboard --logdir`.
#pragma once

#include <cstdint>
#include <fstream>
#include <string>

namespace heft {

class TensorBoardWriter {
 public:
  // Creates `dir` and a new events.out.tfevents.<time>.<host> file in it.
  // Throws heft::Error if it cannot.
  explicit TensorBoardWriter(const std::string& dir);
  ~TensorBoardWriter();

  // Appends a scalar at `step`. Buffered; Flush() writes through.
  void Scalar(const std::string& tag, double value, int64_t step);
  void Flush();
  const std::string& path() const { return path_; }

 private:
  void WriteRecord(const std::string& data);
  std::string path_;
  std::ofstream out_;
};

// CRC-32C (Castagnoli), and TFRecord's masking of it.
uint32_t Crc32c(const void* data, size_t size);
uint32_t MaskedCrc32c(const void* data, size_t size);

}  // namespace heft
