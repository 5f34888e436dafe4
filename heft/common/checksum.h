// Checksums for files and records written by heft.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

namespace heft {

// CRC-32 (IEEE 802.3, the zlib/PNG polynomial). `crc` continues a previous
// value, so data can be fed in pieces.
uint32_t Crc32(const void* data, size_t size, uint32_t crc = 0);
inline uint32_t Crc32(const std::string& data) { return Crc32(data.data(), data.size()); }

}  // namespace heft
