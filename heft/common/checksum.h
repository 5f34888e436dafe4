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

// CRC-64/XZ (ECMA-182 polynomial, reflected, ~0 in and out; xz's check).
// For telling whole files apart: heft's checkpoints and exports end in a
// CRC-32 of what precedes it, so the CRC-32 of any intact one, whatever its
// contents, is the same constant (the CRC residue 0x2144DF1C); a CRC of
// another polynomial has no such blind spot.
uint64_t Crc64(const void* data, size_t size, uint64_t crc = 0);
inline uint64_t Crc64(const std::string& data) { return Crc64(data.data(), data.size()); }

}  // namespace heft
