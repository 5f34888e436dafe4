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

}  // namespace heft
