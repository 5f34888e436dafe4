#include "heft/common/checksum.h"

#include <zlib.h>

#include <algorithm>
#include <climits>

namespace heft {

// zlib's CRC-32 is the same checksum (polynomial 0xEDB88320, reflected,
// ~0 in and out), several times faster than a byte-wise table: parameter
// blobs of ~10 MB are checked at every hop.
uint32_t Crc32(const void* data, size_t size, uint32_t crc) {
  const auto* p = static_cast<const Bytef*>(data);
  uLong c = crc;
  while (size > 0) {
    const uInt n = static_cast<uInt>(std::min<size_t>(size, UINT_MAX));
    c = crc32(c, p, n);
    p += n;
    size -= n;
  }
  return static_cast<uint32_t>(c);
}

namespace {

struct Crc64Table {
  uint64_t entry[8][256];
  Crc64Table() {
    constexpr uint64_t kPoly = 0xC96C5795D7870F42ull;  // ECMA-182, reflected
    for (uint64_t i = 0; i < 256; ++i) {
      uint64_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? (c >> 1) ^ kPoly : c >> 1;
      entry[0][i] = c;
    }
    // Slicing by 8: entry[k][i] advances entry[k - 1][i] by one zero byte.
    for (int k = 1; k < 8; ++k) {
      for (int i = 0; i < 256; ++i) entry[k][i] = (entry[k - 1][i] >> 8) ^ entry[0][entry[k - 1][i] & 0xFF];
    }
  }
};

}  // namespace

uint64_t Crc64(const void* data, size_t size, uint64_t crc) {
  static const Crc64Table table;
  const auto& t = table.entry;
  const auto* p = static_cast<const unsigned char*>(data);
  uint64_t c = ~crc;
  for (; size >= 8; size -= 8, p += 8) {
    uint64_t word = 0;
    for (int b = 0; b < 8; ++b) word |= static_cast<uint64_t>(p[b]) << (8 * b);  // little-endian
    c ^= word;
    c = t[7][c & 0xFF] ^ t[6][(c >> 8) & 0xFF] ^ t[5][(c >> 16) & 0xFF] ^ t[4][(c >> 24) & 0xFF] ^
        t[3][(c >> 32) & 0xFF] ^ t[2][(c >> 40) & 0xFF] ^ t[1][(c >> 48) & 0xFF] ^ t[0][c >> 56];
  }
  for (; size > 0; --size, ++p) c = t[0][(c ^ *p) & 0xFF] ^ (c >> 8);
  return ~c;
}

}  // namespace heft
