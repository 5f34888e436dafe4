#include "heft/rl/checkpoint.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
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

std::string SerializeCheckpoint(const Checkpoint& checkpoint) {
  config::CheckpointFile file;
  *file.mutable_manifest() = checkpoint.manifest;
  for (const auto& [name, t] : checkpoint.tensors) {
    auto* nt = file.mutable_tensors()->add_tensors();
    nt->set_name(name);
    for (auto s : t.shape) nt->add_shape(s);
    nt->set_data(std::string(reinterpret_cast<const char*>(t.data.data()), t.data.size() * sizeof(float)));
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
    if (nt.data().size() != static_cast<size_t>(t.numel()) * sizeof(float)) {
      ThrowError("{}: tensor '{}' holds {} bytes for {} values", source, nt.name(), nt.data().size(), t.numel());
    }
    t.data.resize(t.numel());
    std::memcpy(t.data.data(), nt.data().data(), nt.data().size());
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
      ::close(fd);
      fs::remove(tmp);
      ThrowError("{}: write failed", tmp);
    }
    written += static_cast<size_t>(n);
  }
  const bool synced = ::fsync(fd) == 0;
  const bool closed = ::close(fd) == 0;
  if (!synced || !closed) {
    fs::remove(tmp);
    ThrowError("{}: fsync/close failed; {} was not written", tmp, path);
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
