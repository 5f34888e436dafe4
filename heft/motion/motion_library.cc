#include "heft/motion/motion_library.h"

#include <fcntl.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <unordered_map>

#include <zstd.h>

#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/motion_library.pb.h"

namespace heft {
namespace {

namespace fs = std::filesystem;

constexpr char kIndexFile[] = "index.pb";
// A new shard starts once the current one passes this size.
constexpr uint64_t kShardBytes = 256ull << 20;
constexpr int kZstdLevel = 3;

void PutU32(uint32_t v, char* out) {
  for (int i = 0; i < 4; ++i) out[i] = static_cast<char>((v >> (8 * i)) & 0xFF);
}
uint32_t GetU32(const char* in) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<uint32_t>(static_cast<uint8_t>(in[i])) << (8 * i);
  return v;
}

template <typename Repeated>
void ToFloats(const std::vector<double>& in, Repeated* out) {
  out->Reserve(static_cast<int>(in.size()));
  for (double v : in) out->Add(static_cast<float>(v));
}

void FillStream(const Clip& clip, library::StreamRecord* s) {
  s->set_num_frames(clip.num_frames);
  ToFloats(clip.root_pos, s->mutable_root_pos());
  ToFloats(clip.root_quat, s->mutable_root_quat());
  ToFloats(clip.root_lin_vel, s->mutable_root_lin_vel());
  ToFloats(clip.root_ang_vel, s->mutable_root_ang_vel());
  ToFloats(clip.joint_pos, s->mutable_joint_pos());
  ToFloats(clip.joint_vel, s->mutable_joint_vel());
  ToFloats(clip.body_pos, s->mutable_body_pos());
  ToFloats(clip.body_quat, s->mutable_body_quat());
  ToFloats(clip.body_lin_vel, s->mutable_body_lin_vel());
  ToFloats(clip.body_ang_vel, s->mutable_body_ang_vel());
  s->set_foot_contact(std::string(clip.foot_contact.begin(), clip.foot_contact.end()));
}

template <typename Repeated>
void FromFloats(const Repeated& in, std::vector<double>* out) {
  out->assign(in.begin(), in.end());
}

Clip ReadStream(const library::StreamRecord& s, const std::string& name, const library::LibraryIndex& index) {
  Clip clip;
  clip.name = name;
  clip.fps = index.fps();
  clip.num_frames = s.num_frames();
  clip.joint_names.assign(index.joint_names().begin(), index.joint_names().end());
  clip.body_names.assign(index.body_names().begin(), index.body_names().end());
  FromFloats(s.root_pos(), &clip.root_pos);
  FromFloats(s.root_quat(), &clip.root_quat);
  FromFloats(s.root_lin_vel(), &clip.root_lin_vel);
  FromFloats(s.root_ang_vel(), &clip.root_ang_vel);
  FromFloats(s.joint_pos(), &clip.joint_pos);
  FromFloats(s.joint_vel(), &clip.joint_vel);
  FromFloats(s.body_pos(), &clip.body_pos);
  FromFloats(s.body_quat(), &clip.body_quat);
  FromFloats(s.body_lin_vel(), &clip.body_lin_vel);
  FromFloats(s.body_ang_vel(), &clip.body_ang_vel);
  clip.foot_contact.assign(s.foot_contact().begin(), s.foot_contact().end());
  // float32 storage: renormalize root quaternions exactly.
  for (int f = 0; f < clip.num_frames && static_cast<size_t>(4 * f + 3) < clip.root_quat.size(); ++f) {
    double* q = &clip.root_quat[4 * f];
    const double n = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (n > 0) {
      for (int i = 0; i < 4; ++i) q[i] /= n;
    }
  }
  return clip;
}

std::string ShardName(int i) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "shard-%05d.bin", i);
  return buf;
}

}  // namespace

// --- writer -------------------------------------------------------------------

struct MotionLibraryWriter::Impl {
  std::string dir;
  library::LibraryIndex index;
  std::ofstream shard;
  uint64_t shard_offset = 0;
  std::unordered_map<std::string, int> names;
  bool finished = false;
};

MotionLibraryWriter::MotionLibraryWriter(const std::string& dir, const std::string& robot,
                                         const std::vector<std::string>& joint_names,
                                         const std::vector<std::string>& body_names, double fps, bool overwrite)
    : impl_(std::make_unique<Impl>()) {
  impl_->dir = dir;
  if (fs::exists(fs::path(dir) / kIndexFile)) {
    if (!overwrite) ThrowError("{}: a motion library exists already (use --overwrite to replace it)", dir);
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string n = e.path().filename().string();
      if (n == kIndexFile || n.rfind("shard-", 0) == 0) fs::remove(e.path());
    }
  }
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) ThrowError("{}: cannot create the library directory: {}", dir, ec.message());
  auto& idx = impl_->index;
  idx.set_format_version(kMotionLibraryFormatVersion);
  idx.set_robot(robot);
  idx.set_fps(fps);
  for (const auto& n : joint_names) idx.add_joint_names(n);
  for (const auto& n : body_names) idx.add_body_names(n);
}

MotionLibraryWriter::~MotionLibraryWriter() = default;

void MotionLibraryWriter::Add(const Clip& clean, const Clip* raw, const std::string& source,
                              const std::string& split) {
  auto& im = *impl_;
  HEFT_CHECK(!im.finished, "Add after Finish");
  const auto& idx = im.index;
  clean.Validate();
  auto check_names = [&](const Clip& c) {
    if (std::vector<std::string>(idx.joint_names().begin(), idx.joint_names().end()) != c.joint_names) {
      ThrowError("{}: clip '{}': joint names differ from the library's (robot {})", im.dir, c.name, idx.robot());
    }
    if (std::vector<std::string>(idx.body_names().begin(), idx.body_names().end()) != c.body_names) {
      ThrowError("{}: clip '{}': body names differ from the library's", im.dir, c.name);
    }
    if (std::abs(c.fps - idx.fps()) > 1e-9) {
      ThrowError("{}: clip '{}': fps {} differs from the library's {}", im.dir, c.name, c.fps, idx.fps());
    }
  };
  check_names(clean);
  if (raw != nullptr) {
    raw->Validate();
    CheckPairedStreams(clean, *raw);
  }
  if (im.names.count(clean.name)) ThrowError("{}: clip name '{}' is already in the library", im.dir, clean.name);

  library::ClipRecord record;
  record.set_name(clean.name);
  FillStream(clean, record.mutable_clean());
  if (raw != nullptr) FillStream(*raw, record.mutable_raw());
  const std::string bytes = record.SerializeAsString();
  std::string packed(ZSTD_compressBound(bytes.size()), '\0');
  const size_t packed_size = ZSTD_compress(packed.data(), packed.size(), bytes.data(), bytes.size(), kZstdLevel);
  if (ZSTD_isError(packed_size)) ThrowError("{}: clip '{}': zstd: {}", im.dir, clean.name, ZSTD_getErrorName(packed_size));
  packed.resize(packed_size);

  // Open a new shard when needed.
  if (!im.shard.is_open() || im.shard_offset >= kShardBytes) {
    if (im.shard.is_open()) im.shard.close();
    const std::string name = ShardName(im.index.shards_size());
    im.index.add_shards(name);
    im.shard.open(fs::path(im.dir) / name, std::ios::binary | std::ios::trunc);
    if (!im.shard) ThrowError("{}: cannot write shard {}", im.dir, name);
    im.shard_offset = 0;
  }
  char header[8];
  PutU32(static_cast<uint32_t>(packed.size()), header);
  PutU32(Crc32(packed), header + 4);
  im.shard.write(header, 8);
  im.shard.write(packed.data(), static_cast<std::streamsize>(packed.size()));
  if (!im.shard) ThrowError("{}: write failed for clip '{}'", im.dir, clean.name);

  auto* e = im.index.add_clips();
  e->set_name(clean.name);
  e->set_shard(im.index.shards_size() - 1);
  e->set_offset(im.shard_offset);
  e->set_compressed_size(static_cast<uint32_t>(packed.size()));
  e->set_num_frames(clean.num_frames);
  e->set_has_raw(raw != nullptr);
  e->set_source(source);
  e->set_split(split);
  im.names[clean.name] = im.index.clips_size() - 1;
  im.shard_offset += 8 + packed.size();
}

void MotionLibraryWriter::Finish() {
  auto& im = *impl_;
  if (im.finished) return;
  if (im.shard.is_open()) {
    im.shard.flush();
    im.shard.close();
  }
  const fs::path tmp = fs::path(im.dir) / (std::string(kIndexFile) + ".tmp");
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out || !im.index.SerializeToOstream(&out)) ThrowError("{}: cannot write the index", im.dir);
  }
  fs::rename(tmp, fs::path(im.dir) / kIndexFile);
  im.finished = true;
}

// --- reader -------------------------------------------------------------------

struct MotionLibrary::Impl {
  std::string dir;
  library::LibraryIndex index;
  std::vector<std::string> joint_names, body_names;
  std::vector<LibraryEntry> entries;
  std::unordered_map<std::string, int> by_name;
  std::vector<int> shard_fds;
  ~Impl() {
    for (int fd : shard_fds) {
      if (fd >= 0) ::close(fd);
    }
  }
};

MotionLibrary::MotionLibrary() : impl_(std::make_unique<Impl>()) {}
MotionLibrary::~MotionLibrary() = default;

std::shared_ptr<const MotionLibrary> MotionLibrary::Open(const std::string& dir) {
  std::shared_ptr<MotionLibrary> lib(new MotionLibrary());
  auto& im = *lib->impl_;
  im.dir = dir;
  const fs::path index_path = fs::path(dir) / kIndexFile;
  std::ifstream in(index_path, std::ios::binary);
  if (!in) ThrowError("{}: not a motion library (no {})", dir, kIndexFile);
  if (!im.index.ParseFromIstream(&in)) ThrowError("{}: corrupt index (protobuf parse failed)", index_path.string());
  const auto& idx = im.index;
  if (idx.format_version() != kMotionLibraryFormatVersion) {
    ThrowError("{}: field format_version: {} is not supported (this heft reads version {})", index_path.string(),
               idx.format_version(), kMotionLibraryFormatVersion);
  }
  if (!(idx.fps() > 0)) ThrowError("{}: field fps: {} (must be > 0)", index_path.string(), idx.fps());
  im.joint_names.assign(idx.joint_names().begin(), idx.joint_names().end());
  im.body_names.assign(idx.body_names().begin(), idx.body_names().end());
  for (const auto& shard : idx.shards()) {
    const fs::path p = fs::path(dir) / shard;
    const int fd = ::open(p.c_str(), O_RDONLY | O_CLOEXEC);
    if (fd < 0) ThrowError("{}: shard {} is missing or unreadable", dir, shard);
    im.shard_fds.push_back(fd);
  }
  im.entries.reserve(idx.clips_size());
  for (int i = 0; i < idx.clips_size(); ++i) {
    const auto& e = idx.clips(i);
    if (e.shard() < 0 || e.shard() >= idx.shards_size()) {
      ThrowError("{}: field clips[{}].shard: {} (library has {} shards)", index_path.string(), i, e.shard(),
                 idx.shards_size());
    }
    if (!im.by_name.emplace(e.name(), i).second) {
      ThrowError("{}: field clips[{}].name: '{}' appears twice", index_path.string(), i, e.name());
    }
    im.entries.push_back({e.name(), e.num_frames(), e.has_raw(), e.source(), e.split()});
  }
  return lib;
}

const std::string& MotionLibrary::dir() const { return impl_->dir; }
const std::string& MotionLibrary::robot() const { return impl_->index.robot(); }
double MotionLibrary::fps() const { return impl_->index.fps(); }
const std::vector<std::string>& MotionLibrary::joint_names() const { return impl_->joint_names; }
const std::vector<std::string>& MotionLibrary::body_names() const { return impl_->body_names; }
size_t MotionLibrary::size() const { return impl_->entries.size(); }
const LibraryEntry& MotionLibrary::entry(size_t i) const { return impl_->entries.at(i); }

int MotionLibrary::Find(const std::string& name) const {
  const auto it = impl_->by_name.find(name);
  return it == impl_->by_name.end() ? -1 : it->second;
}

ReferenceMotion MotionLibrary::Load(size_t i) const {
  const auto& im = *impl_;
  if (i >= im.entries.size()) ThrowError("{}: clip index {} out of range (library has {})", im.dir, i, im.entries.size());
  const auto& e = im.index.clips(static_cast<int>(i));
  const std::string where = fmt::format("{}: clip '{}' ({} at offset {})", im.dir, e.name(),
                                        im.index.shards(e.shard()), e.offset());
  // Header: compressed size, CRC-32.
  std::string buffer(8 + static_cast<size_t>(e.compressed_size()), '\0');
  const ssize_t got = ::pread(im.shard_fds[e.shard()], buffer.data(), buffer.size(), static_cast<off_t>(e.offset()));
  if (got != static_cast<ssize_t>(buffer.size())) {
    ThrowError("{}: truncated shard (read {} of {} bytes)", where, got < 0 ? 0 : got, buffer.size());
  }
  if (GetU32(buffer.data()) != e.compressed_size()) {
    ThrowError("{}: record size {} differs from the index's {}", where, GetU32(buffer.data()), e.compressed_size());
  }
  const char* packed = buffer.data() + 8;
  if (Crc32(packed, e.compressed_size()) != GetU32(buffer.data() + 4)) ThrowError("{}: checksum mismatch (corrupt record)", where);
  const unsigned long long raw_size = ZSTD_getFrameContentSize(packed, e.compressed_size());
  if (raw_size == ZSTD_CONTENTSIZE_ERROR || raw_size == ZSTD_CONTENTSIZE_UNKNOWN) ThrowError("{}: not a zstd frame", where);
  std::string bytes(raw_size, '\0');
  const size_t n = ZSTD_decompress(bytes.data(), bytes.size(), packed, e.compressed_size());
  if (ZSTD_isError(n) || n != raw_size) ThrowError("{}: zstd decompression failed", where);
  library::ClipRecord record;
  if (!record.ParseFromString(bytes)) ThrowError("{}: record does not parse", where);
  if (record.name() != e.name()) ThrowError("{}: record names clip '{}'", where, record.name());
  if (record.clean().num_frames() != e.num_frames()) {
    ThrowError("{}: record has {} frames, the index says {}", where, record.clean().num_frames(), e.num_frames());
  }

  ReferenceMotion motion;
  motion.name = e.name();
  try {
    auto clean = std::make_shared<Clip>(ReadStream(record.clean(), e.name(), im.index));
    clean->Validate();
    motion.clean = clean;
    if (record.has_raw()) {
      auto raw = std::make_shared<Clip>(ReadStream(record.raw(), e.name() + "_raw", im.index));
      raw->Validate();
      CheckPairedStreams(*clean, *raw);
      motion.raw = raw;
    } else {
      motion.raw = clean;
    }
  } catch (const Error& err) {
    ThrowError("{}: {}", where, err.what());
  }
  return motion;
}

std::shared_ptr<MotionSet> MotionLibrary::LoadSet(const std::vector<int>& indices) const {
  auto set = std::make_shared<MotionSet>();
  auto add = [&](size_t i) {
    ReferenceMotion m = Load(i);
    if (m.paired()) {
      set->AddPair(m.clean, m.raw);
    } else {
      set->Add(m.clean);
    }
  };
  if (indices.empty()) {
    for (size_t i = 0; i < size(); ++i) add(i);
  } else {
    for (int i : indices) add(static_cast<size_t>(i));
  }
  return set;
}

std::shared_ptr<MotionSet> LoadPairedSet(const MotionLibrary& teacher, const MotionLibrary& student) {
  if (teacher.joint_names() != student.joint_names()) {
    for (size_t i = 0; i < std::min(teacher.joint_names().size(), student.joint_names().size()); ++i) {
      if (teacher.joint_names()[i] != student.joint_names()[i]) {
        ThrowError("paired libraries {} / {}: joint_names[{}] differs: '{}' vs '{}'", teacher.dir(), student.dir(), i,
                   teacher.joint_names()[i], student.joint_names()[i]);
      }
    }
    ThrowError("paired libraries {} / {}: joint count differs: {} vs {}", teacher.dir(), student.dir(),
               teacher.joint_names().size(), student.joint_names().size());
  }
  if (teacher.body_names() != student.body_names()) {
    for (size_t i = 0; i < std::min(teacher.body_names().size(), student.body_names().size()); ++i) {
      if (teacher.body_names()[i] != student.body_names()[i]) {
        ThrowError("paired libraries {} / {}: body_names[{}] differs: '{}' vs '{}'", teacher.dir(), student.dir(), i,
                   teacher.body_names()[i], student.body_names()[i]);
      }
    }
    ThrowError("paired libraries {} / {}: body count differs: {} vs {}", teacher.dir(), student.dir(),
               teacher.body_names().size(), student.body_names().size());
  }
  if (teacher.size() != student.size()) {
    ThrowError("paired libraries {} / {}: motion count differs: {} teacher clips vs {} student clips", teacher.dir(),
               student.dir(), teacher.size(), student.size());
  }
  if (teacher.robot() != student.robot()) {
    ThrowError("paired libraries {} / {}: robot differs: '{}' vs '{}'", teacher.dir(), student.dir(), teacher.robot(),
               student.robot());
  }
  // The whole mapping is checked from the indexes before any clip loads.
  std::vector<int> mapping(teacher.size());
  for (size_t i = 0; i < teacher.size(); ++i) {
    const auto& te = teacher.entry(i);
    const int j = student.Find(te.name);
    if (j < 0) ThrowError("paired libraries: teacher clip '{}' has no student clip in {}", te.name, student.dir());
    if (student.entry(j).num_frames != te.num_frames) {
      ThrowError("paired clip '{}': sequence length differs: teacher {} frames, student {} frames", te.name,
                 te.num_frames, student.entry(j).num_frames);
    }
    mapping[i] = j;
  }
  auto set = std::make_shared<MotionSet>();
  for (size_t i = 0; i < teacher.size(); ++i) {
    set->AddPair(teacher.Load(i).clean, student.Load(static_cast<size_t>(mapping[i])).clean);
  }
  return set;
}

MergeSummary MergeMotionLibraries(const std::vector<std::string>& in, const std::string& out, bool overwrite,
                                  const std::string& split) {
  if (in.empty()) ThrowError("motion merge: no input libraries");
  const fs::path out_path = fs::weakly_canonical(out);
  std::vector<std::shared_ptr<const MotionLibrary>> libs;
  for (const auto& dir : in) {
    if (fs::weakly_canonical(dir) == out_path) ThrowError("motion merge: the output {} is also an input", out);
    libs.push_back(MotionLibrary::Open(dir));
    const MotionLibrary& a = *libs.front();
    const MotionLibrary& b = *libs.back();
    auto mismatch = [&](const char* what, const std::string& first, const std::string& other) {
      ThrowError("motion merge: library {} has {} {}, the first input {} has {}", dir, what, other, in.front(), first);
    };
    if (b.robot() != a.robot()) mismatch("robot", a.robot(), b.robot());
    if (b.fps() != a.fps()) mismatch("fps", fmt::format("{}", a.fps()), fmt::format("{}", b.fps()));
    if (b.joint_names() != a.joint_names()) {
      mismatch("joints", fmt::format("{}", fmt::join(a.joint_names(), ",")), fmt::format("{}", fmt::join(b.joint_names(), ",")));
    }
    if (b.body_names() != a.body_names()) {
      mismatch("bodies", fmt::format("{}", fmt::join(a.body_names(), ",")), fmt::format("{}", fmt::join(b.body_names(), ",")));
    }
  }
  std::unordered_map<std::string, std::string> owner;  // clip name -> its library
  for (size_t l = 0; l < libs.size(); ++l) {
    for (size_t i = 0; i < libs[l]->size(); ++i) {
      const auto [it, fresh] = owner.emplace(libs[l]->entry(i).name, in[l]);
      if (!fresh) ThrowError("motion merge: clip '{}' is in both {} and {}", it->first, it->second, in[l]);
    }
  }
  const MotionLibrary& first = *libs.front();
  MotionLibraryWriter writer(out, first.robot(), first.joint_names(), first.body_names(), first.fps(), overwrite);
  MergeSummary summary;
  for (const auto& lib : libs) {
    for (size_t i = 0; i < lib->size(); ++i) {
      const ReferenceMotion m = lib->Load(i);
      writer.Add(*m.clean, m.paired() ? m.raw.get() : nullptr, lib->entry(i).source,
                 split.empty() ? lib->entry(i).split : split);
      ++summary.clips;
      summary.paired += m.paired() ? 1 : 0;
    }
  }
  writer.Finish();
  return summary;
}

}  // namespace heft
