#include "heft/rl/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include <google/protobuf/io/coded_stream.h>

#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/rl/shipped_manifest.h"

namespace heft {
namespace {

namespace fs = std::filesystem;
constexpr char kMagic[8] = {'H', 'E', 'F', 'T', 'C', 'K', 'P', 'T'};
constexpr uint32_t kVersion = 1;

void Put(uint64_t v, int bytes, std::string* out) {
  for (int i = 0; i < bytes; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xFF));
}
uint64_t Get(const char* p, int bytes) {
  uint64_t v = 0;
  for (int i = 0; i < bytes; ++i) v |= static_cast<uint64_t>(static_cast<uint8_t>(p[i])) << (8 * i);
  return v;
}

std::vector<std::pair<int64_t, std::string>> ListCheckpoints(const std::string& dir,
                                                            config::TrainConfig::Phase phase) {
  std::vector<std::pair<int64_t, std::string>> found;
  if (!fs::is_directory(dir)) return found;
  const std::string prefix = PhaseName(phase) + "_";
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n.rfind(prefix, 0) != 0 || e.path().extension() != ".ckpt") continue;
    const std::string digits = n.substr(prefix.size(), n.size() - prefix.size() - 5);
    if (digits.empty() || !std::all_of(digits.begin(), digits.end(), ::isdigit)) continue;
    found.emplace_back(std::stoll(digits), e.path().string());
  }
  std::sort(found.begin(), found.end());
  return found;
}

}  // namespace

std::string PhaseName(config::TrainConfig::Phase phase) {
  std::string name = config::TrainConfig::Phase_Name(phase);
  std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
  return name;
}

int64_t HostTensor::numel() const {
  int64_t n = 1;
  for (int64_t s : shape) n *= s;
  return n;
}

const HostTensor& Checkpoint::Get(const std::string& name, const std::string& source,
                                  const std::vector<int64_t>& shape) const {
  const auto it = tensors.find(name);
  if (it == tensors.end()) ThrowError("{}: checkpoint has no tensor '{}'", source, name);
  if (!shape.empty() && it->second.shape != shape) {
    std::string want, got;
    for (auto s : shape) want += fmt::format("{} ", s);
    for (auto s : it->second.shape) got += fmt::format("{} ", s);
    ThrowError("{}: tensor '{}' has shape [{}], expected [{}]", source, name, got, want);
  }
  return it->second;
}

uint16_t FloatToHalf(float value) {
  uint32_t f;
  std::memcpy(&f, &value, 4);
  const uint32_t sign = (f >> 16) & 0x8000u;
  const uint32_t abs = f & 0x7FFFFFFFu;
  if (abs >= 0x7F800000u) return static_cast<uint16_t>(sign | 0x7C00u | (abs > 0x7F800000u ? 0x200u : 0u));
  if (abs >= 0x477FF000u) return static_cast<uint16_t>(sign | 0x7C00u);  // rounds past 65504: infinity
  if (abs < 0x38800000u) {
    // Subnormal half (or zero): value = m * 2^-24.
    if (abs < 0x33000000u) return static_cast<uint16_t>(sign);  // below half the smallest subnormal
    const uint32_t e = abs >> 23, m = (abs & 0x7FFFFFu) | 0x800000u;
    const uint32_t shift = 126 - e;  // 14..24
    uint32_t h = m >> shift;
    const uint32_t rest = m & ((1u << shift) - 1), half = 1u << (shift - 1);
    if (rest > half || (rest == half && (h & 1u))) ++h;
    return static_cast<uint16_t>(sign | h);
  }
  uint32_t h = ((abs >> 13) - (112u << 10));
  const uint32_t rest = abs & 0x1FFFu;
  if (rest > 0x1000u || (rest == 0x1000u && (h & 1u))) ++h;
  return static_cast<uint16_t>(sign | h);
}

float HalfToFloat(uint16_t half) {
  const uint32_t sign = static_cast<uint32_t>(half & 0x8000u) << 16;
  const uint32_t e = (half >> 10) & 0x1Fu, m = half & 0x3FFu;
  uint32_t f;
  if (e == 0x1F) {
    f = sign | 0x7F800000u | (m << 13);
  } else if (e != 0) {
    f = sign | ((e + 112u) << 23) | (m << 13);
  } else if (m == 0) {
    f = sign;
  } else {
    const float v = static_cast<float>(m) * (1.0f / 16777216.0f);  // m * 2^-24
    std::memcpy(&f, &v, 4);
    f |= sign;
  }
  float out;
  std::memcpy(&out, &f, 4);
  return out;
}

void QuantizeTensor(const std::string& name, config::TensorEncoding encoding, HostTensor* t) {
  for (float v : t->data) {
    if (!std::isfinite(v)) ThrowError("tensor '{}': a non-finite value cannot be quantized", name);
  }
  t->row_scale.clear();
  t->encoding = encoding;
  if (encoding == config::FLOAT16) {
    for (float& v : t->data) {
      if (std::abs(v) > 65504.0f) ThrowError("tensor '{}': value {} is outside binary16's range", name, v);
      v = HalfToFloat(FloatToHalf(v));
    }
  } else if (encoding == config::INT8_ROW_SCALED) {
    if (t->shape.empty() || t->shape[0] <= 0) ThrowError("tensor '{}': INT8_ROW_SCALED needs rows", name);
    const int64_t rows = t->shape[0], cols = t->numel() / rows;
    t->row_scale.resize(rows);
    for (int64_t r = 0; r < rows; ++r) {
      float* row = t->data.data() + r * cols;
      float peak = 0;
      for (int64_t c = 0; c < cols; ++c) peak = std::max(peak, std::abs(row[c]));
      // A row whose peak / 127 would not be a normal float (all zeros, or
      // below about 1.5e-36) is flushed to zero with scale 1.
      const float scale = peak >= FLT_MIN * 127.0f ? peak / 127.0f : 1.0f;
      if (scale == 1.0f && peak < FLT_MIN * 127.0f) std::fill(row, row + cols, 0.0f);
      t->row_scale[r] = scale;
      for (int64_t c = 0; c < cols; ++c) row[c] = std::clamp(std::nearbyint(row[c] / scale), -127.0f, 127.0f) * scale;
    }
  } else if (encoding != config::FLOAT32) {
    ThrowError("tensor '{}': unknown encoding {}", name, static_cast<int>(encoding));
  }
}

bool OnEncodingGrid(config::TensorEncoding encoding, float v, float row_scale) {
  if (encoding == config::FLOAT16) return HalfToFloat(FloatToHalf(v)) == v;
  if (encoding == config::INT8_ROW_SCALED) {
    const float q = std::nearbyint(v / row_scale);
    return q >= -127 && q <= 127 && q * row_scale == v;
  }
  return true;
}

namespace {

// The tensor's values in its encoding; throws if a value is off its grid.
std::string EncodeTensor(const std::string& name, const HostTensor& t) {
  std::string bytes;
  if (t.encoding == config::FLOAT32) {
    return std::string(reinterpret_cast<const char*>(t.data.data()), t.data.size() * sizeof(float));
  }
  if (t.encoding == config::FLOAT16) {
    bytes.resize(t.data.size() * 2);
    for (size_t i = 0; i < t.data.size(); ++i) {
      if (!OnEncodingGrid(config::FLOAT16, t.data[i], 1.0f)) {
        ThrowError("tensor '{}' is marked FLOAT16 but value {} is not a binary16 value", name, t.data[i]);
      }
      const uint16_t h = FloatToHalf(t.data[i]);
      bytes[2 * i] = static_cast<char>(h & 0xFF);
      bytes[2 * i + 1] = static_cast<char>(h >> 8);
    }
    return bytes;
  }
  if (t.encoding == config::INT8_ROW_SCALED) {
    const int64_t rows = t.shape.empty() ? 0 : t.shape[0];
    if (rows <= 0 || static_cast<int64_t>(t.row_scale.size()) != rows) {
      ThrowError("tensor '{}' is marked INT8_ROW_SCALED with {} row scales for {} rows", name, t.row_scale.size(), rows);
    }
    const int64_t cols = t.numel() / rows;
    bytes.resize(t.data.size());
    for (int64_t r = 0; r < rows; ++r) {
      for (int64_t c = 0; c < cols; ++c) {
        const float v = t.data[r * cols + c];
        if (!OnEncodingGrid(config::INT8_ROW_SCALED, v, t.row_scale[r])) {
          ThrowError("tensor '{}' is marked INT8_ROW_SCALED but value {} (row {}) is not on its grid", name, v, r);
        }
        bytes[r * cols + c] = static_cast<char>(static_cast<int8_t>(std::nearbyint(v / t.row_scale[r])));
      }
    }
    return bytes;
  }
  ThrowError("tensor '{}': unknown encoding {}", name, static_cast<int>(t.encoding));
}

}  // namespace

std::string SerializeCheckpoint(const Checkpoint& checkpoint) {
  config::CheckpointFile file;
  *file.mutable_manifest() = checkpoint.manifest;
  for (const auto& [name, t] : checkpoint.tensors) {
    auto* nt = file.mutable_tensors()->add_tensors();
    nt->set_name(name);
    for (auto s : t.shape) nt->add_shape(s);
    nt->set_data(EncodeTensor(name, t));
    if (t.encoding != config::FLOAT32) nt->set_encoding(t.encoding);
    for (float s : t.row_scale) nt->add_row_scale(s);
  }
  std::string bytes(kMagic, sizeof(kMagic));
  Put(kVersion, 4, &bytes);
  const std::string body = file.SerializeAsString();
  Put(body.size(), 8, &bytes);
  bytes += body;
  Put(Crc32(bytes), 4, &bytes);
  return bytes;
}

void VerifyCheckpointBytes(std::string_view bytes, const std::string& source) {
  if (bytes.size() < 24 || std::memcmp(bytes.data(), kMagic, 8) != 0) ThrowError("{}: not a heft checkpoint", source);
  const uint32_t version = static_cast<uint32_t>(Get(bytes.data() + 8, 4));
  if (version != kVersion) ThrowError("{}: checkpoint version {} (this heft reads {})", source, version, kVersion);
  const uint64_t body_size = Get(bytes.data() + 12, 8);
  if (bytes.size() != 20 + body_size + 4) {
    ThrowError("{}: truncated checkpoint ({} bytes, header says {})", source, bytes.size(), 24 + body_size);
  }
  const uint32_t stored = static_cast<uint32_t>(Get(bytes.data() + 20 + body_size, 4));
  if (Crc32(bytes.data(), 20 + body_size) != stored) ThrowError("{}: checksum mismatch (corrupt checkpoint)", source);
}

Checkpoint ParseCheckpoint(std::string_view bytes, const std::string& source) {
  VerifyCheckpointBytes(bytes, source);
  const uint64_t body_size = Get(bytes.data() + 12, 8);
  config::CheckpointFile file;
  if (!file.ParseFromArray(bytes.data() + 20, static_cast<int>(body_size))) ThrowError("{}: checkpoint body does not parse", source);
  Checkpoint c;
  c.manifest = file.manifest();
  for (const auto& nt : file.tensors().tensors()) {
    HostTensor t;
    t.shape.assign(nt.shape().begin(), nt.shape().end());
    t.encoding = nt.encoding();
    if (t.encoding != config::INT8_ROW_SCALED && nt.row_scale_size() > 0) {
      ThrowError("{}: tensor '{}' is {} but has {} row_scale values (only INT8_ROW_SCALED has them)", source,
                 nt.name(), config::TensorEncoding_Name(t.encoding), nt.row_scale_size());
    }
    const size_t width = t.encoding == config::FLOAT16 ? 2 : t.encoding == config::INT8_ROW_SCALED ? 1 : 4;
    if (nt.data().size() != static_cast<size_t>(t.numel()) * width) {
      ThrowError("{}: tensor '{}' holds {} bytes for {} values of {}", source, nt.name(), nt.data().size(), t.numel(),
                 config::TensorEncoding_Name(t.encoding));
    }
    t.data.resize(t.numel());
    const auto* raw = reinterpret_cast<const uint8_t*>(nt.data().data());
    if (t.encoding == config::FLOAT32) {
      std::memcpy(t.data.data(), raw, nt.data().size());
    } else if (t.encoding == config::FLOAT16) {
      for (int64_t i = 0; i < t.numel(); ++i) t.data[i] = HalfToFloat(static_cast<uint16_t>(raw[2 * i] | raw[2 * i + 1] << 8));
    } else {
      const int64_t rows = t.shape.empty() ? 0 : t.shape[0];
      if (rows <= 0 || nt.row_scale_size() != rows) {
        ThrowError("{}: tensor '{}' is INT8_ROW_SCALED with {} row scales for {} rows", source, nt.name(),
                   nt.row_scale_size(), rows);
      }
      t.row_scale.assign(nt.row_scale().begin(), nt.row_scale().end());
      for (int64_t r = 0; r < rows; ++r) {
        if (!(t.row_scale[r] > 0) || !std::isfinite(t.row_scale[r])) {
          ThrowError("{}: tensor '{}' field row_scale[{}]: {} (expected a finite scale > 0)", source, nt.name(), r,
                     t.row_scale[r]);
        }
      }
      const int64_t cols = t.numel() / rows;
      for (int64_t i = 0; i < t.numel(); ++i) {
        const int8_t q = static_cast<int8_t>(raw[i]);
        if (q == -128) ThrowError("{}: tensor '{}' holds int8 -128 at {} (the grid is -127..127)", source, nt.name(), i);
        t.data[i] = static_cast<float>(q) * t.row_scale[i / cols];
      }
    }
    c.tensors[nt.name()] = std::move(t);
  }
  return c;
}

config::CheckpointManifest ParseCheckpointManifest(std::string_view bytes, const std::string& source) {
  VerifyCheckpointBytes(bytes, source);
  const uint64_t body_size = Get(bytes.data() + 12, 8);
  const auto* body = reinterpret_cast<const uint8_t*>(bytes.data() + 20);
  google::protobuf::io::CodedInputStream in(body, static_cast<int>(body_size));
  config::CheckpointManifest manifest;
  // Walk CheckpointFile's top-level fields (tag = field << 3 | wire type): decode the manifest, jump over the rest.
  while (const uint32_t tag = in.ReadTag()) {
    const uint32_t field = tag >> 3;
    bool ok = false;
    uint64_t varint = 0;
    switch (tag & 7) {
      case 0: ok = in.ReadVarint64(&varint); break;
      case 1: ok = in.Skip(8); break;
      case 5: ok = in.Skip(4); break;
      case 2: {
        uint32_t size = 0;
        ok = in.ReadVarint32(&size);
        const int offset = in.CurrentPosition();
        ok = ok && in.Skip(static_cast<int>(size));
        if (ok && field == config::CheckpointFile::kManifestFieldNumber) {
          // A repeated occurrence merges into the first, as a full parse would.
          config::CheckpointManifest part;
          if (!part.ParseFromArray(body + offset, static_cast<int>(size))) {
            ThrowError("{}: checkpoint manifest does not parse", source);
          }
          manifest.MergeFrom(part);
        }
        break;
      }
      default: break;  // groups: not in CheckpointFile
    }
    if (!ok) ThrowError("{}: checkpoint body does not parse", source);
  }
  if (!in.ConsumedEntireMessage()) ThrowError("{}: checkpoint body does not parse", source);
  return manifest;
}

void WriteFileAtomically(const std::string& path, std::string_view bytes) {
  if (fs::path(path).has_parent_path()) fs::create_directories(fs::path(path).parent_path());
  const std::string tmp = path + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) ThrowError("{}: cannot write ({})", tmp, std::strerror(errno));
  size_t written = 0;
  while (written < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
    if (n <= 0) {
      const int error = n < 0 ? errno : ENOSPC;  // a write of 0 bytes: no room
      ::close(fd);
      std::error_code ignored;
      fs::remove(tmp, ignored);
      ThrowError("{}: write failed ({}); {} was not written", tmp, std::strerror(error), path);
    }
    written += static_cast<size_t>(n);
  }
  // (On file systems with delayed allocation a full disk shows here.)
  const bool synced = ::fsync(fd) == 0;
  const int sync_error = synced ? 0 : errno;
  const bool closed = ::close(fd) == 0;
  const int close_error = closed ? 0 : errno;
  if (!synced || !closed) {
    std::error_code ignored;
    fs::remove(tmp, ignored);
    ThrowError("{}: {} failed ({}); {} was not written", tmp, synced ? "close" : "fsync",
               std::strerror(synced ? close_error : sync_error), path);
  }
  fs::rename(tmp, path);
  // Make the rename itself durable.
  const std::string dir = fs::path(path).has_parent_path() ? fs::path(path).parent_path().string() : ".";
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

std::string ReadFileBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowError("{}: cannot open", path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

void WriteCheckpoint(const std::string& path, const Checkpoint& checkpoint) {
  WriteFileAtomically(path, SerializeCheckpoint(checkpoint));
}

Checkpoint ReadCheckpoint(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowError("{}: cannot open checkpoint", path);
  const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  CheckShippedFile(path, bytes);
  return ParseCheckpoint(bytes, path);
}

std::string CheckpointPath(const std::string& dir, config::TrainConfig::Phase phase, int64_t iteration) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), "%s_%08lld.ckpt", PhaseName(phase).c_str(), static_cast<long long>(iteration));
  return (fs::path(dir) / buf).string();
}

std::string LatestCheckpoint(const std::string& dir, config::TrainConfig::Phase phase) {
  const auto found = ListCheckpoints(dir, phase);
  return found.empty() ? "" : found.back().second;
}

std::string BestCheckpointPath(const std::string& run_dir, config::TrainConfig::Phase phase) {
  return (fs::path(run_dir) / "best" / (PhaseName(phase) + ".ckpt")).string();
}

void PruneCheckpoints(const std::string& dir, config::TrainConfig::Phase phase, int keep) {
  auto found = ListCheckpoints(dir, phase);
  for (size_t i = 0; i + static_cast<size_t>(std::max(keep, 1)) < found.size(); ++i) fs::remove(found[i].second);
}

std::string GitRevision() {
  const std::string cmd = "git -C '" + SourceDir() + "' rev-parse --short HEAD 2>/dev/null";
  FILE* pipe = ::popen(cmd.c_str(), "r");
  if (pipe == nullptr) return "unknown";
  char buf[64] = "";
  const bool ok = std::fgets(buf, sizeof(buf), pipe) != nullptr;
  ::pclose(pipe);
  std::string rev = ok ? buf : "";
  while (!rev.empty() && (rev.back() == '\n' || rev.back() == '\r')) rev.pop_back();
  return rev.empty() ? "unknown" : rev;
}

}  // namespace heft
