// heft's versioned on-disk motion library (proto/heft/motion_library.proto,
// docs/motion_library.md): an index plus zstd-compressed, checksummed clip
// records in shard files. Opening reads the index only, so libraries of
// 60,000+ clips open in about a second; clips load one at a time.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "heft/motion/motion_set.h"

namespace heft {

constexpr int kMotionLibraryFormatVersion = 1;

struct LibraryEntry {
  std::string name;
  int num_frames = 0;
  bool has_raw = false;
  std::string source;
  std::string split;
};

// Writes a library directory. Not thread-safe.
class MotionLibraryWriter {
 public:
  // Creates `dir` (and parents). Throws heft::Error if `dir` holds a library
  // already and `overwrite` is false, or cannot be written.
  MotionLibraryWriter(const std::string& dir, const std::string& robot, const std::vector<std::string>& joint_names,
                      const std::vector<std::string>& body_names, double fps, bool overwrite = false);
  ~MotionLibraryWriter();

  // Appends a clip (raw may be null). Throws heft::Error if its names, fps
  // or (for a pair) lengths do not match, or a clip of that name exists.
  void Add(const Clip& clean, const Clip* raw, const std::string& source, const std::string& split = "train");

  // Writes the index atomically (temp file + rename). Until Finish() the
  // directory holds no index and is not a library.
  void Finish();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A library opened for reading. Thread-safe for concurrent LoadClip calls.
class MotionLibrary {
 public:
  // Reads and checks the index. Throws heft::Error naming the path on a
  // missing or corrupt index, an unsupported format version, or a missing
  // shard.
  static std::shared_ptr<const MotionLibrary> Open(const std::string& dir);
  ~MotionLibrary();

  const std::string& dir() const;
  const std::string& robot() const;
  double fps() const;
  const std::vector<std::string>& joint_names() const;
  const std::vector<std::string>& body_names() const;
  size_t size() const;
  const LibraryEntry& entry(size_t i) const;
  // Index of a clip by name; -1 if absent.
  int Find(const std::string& name) const;

  // Reads, checksums, decompresses and validates clip i. Throws heft::Error
  // naming the library, the clip and the problem (bad CRC, truncated shard,
  // array sizes).
  ReferenceMotion Load(size_t i) const;

  // Loads clips `indices` (all when empty) into a MotionSet.
  std::shared_ptr<MotionSet> LoadSet(const std::vector<int>& indices = {}) const;

 private:
  MotionLibrary();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Pairs a teacher (clean) library with a student (raw) library by clip
// name. Checks matched joint names, body names, motion counts and sequence
// lengths; throws heft::Error naming the first mismatch.
std::shared_ptr<MotionSet> LoadPairedSet(const MotionLibrary& teacher, const MotionLibrary& student);

// What MergeMotionLibraries wrote.
struct MergeSummary {
  size_t clips = 0, paired = 0;
};

// Copies every clip of the libraries `in` (in order) into a new library at
// `out`: pairs stay pairs, sources are kept, and so are splits unless
// `split` names one for every clip. Throws heft::Error
// naming the library if a robot, fps, joint or body list differs from the
// first input's, naming the clip and both libraries if two inputs share a
// clip name, and if `out` is one of the inputs or (without `overwrite`)
// holds a library already. Nothing is written before the checks pass.
MergeSummary MergeMotionLibraries(const std::vector<std::string>& in, const std::string& out, bool overwrite,
                                  const std::string& split = "");

}  // namespace heft
