// Checkpoints: a manifest (config, git revision, phase, iteration, frames,
// observation layouts) and named float32 tensors, in one file:
//   "HEFTCKPT" | uint32 LE version (1) | uint64 LE body size |
//   body = CheckpointFile protobuf | uint32 LE CRC-32 of all bytes before it.
// Written atomically (temp file, fsync, rename), so a crash never leaves a
// half-written checkpoint under a final name. Torch-free: the deployable
// runtime reads it with Eigen only.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <string_view>
#include <vector>

#include "heft/train.pb.h"

namespace heft {

struct HostTensor {
  std::vector<int64_t> shape;
  // The values, decoded to float32 whatever the file's encoding.
  std::vector<float> data;
  // How the file stores them (heft export --precision). FLOAT16 and
  // INT8_ROW_SCALED tensors must hold values on their grid
  // (QuantizeTensor); SerializeCheckpoint refuses any other.
  config::TensorEncoding encoding = config::FLOAT32;
  // INT8_ROW_SCALED: one scale per row (shape[0] values).
  std::vector<float> row_scale = {};
  int64_t numel() const;
};

// IEEE 754 binary16 <-> float32 (round to nearest even; overflow to
// infinity). Portable code: F16C kernels convert with the hardware.
uint16_t FloatToHalf(float value);
float HalfToFloat(uint16_t half);

// Rounds `tensor` onto `encoding`'s grid and marks it so: FLOAT16 rounds
// each value to binary16; INT8_ROW_SCALED takes scale = max|row| / 127 for
// each row (rows along the first dimension) and rounds to the nearest
// multiple (a row too small for a normal scale becomes zeros, scale 1). Throws heft::Error naming `name` on a non-finite value or a
// value outside binary16's range.
void QuantizeTensor(const std::string& name, config::TensorEncoding encoding, HostTensor* tensor);

// Whether `value` lies on `encoding`'s grid (a value QuantizeTensor could
// have produced): FLOAT32 always; FLOAT16 a binary16 value; INT8_ROW_SCALED
// q * row_scale with q an integer in [-127, 127].
bool OnEncodingGrid(config::TensorEncoding encoding, float value, float row_scale);

struct Checkpoint {
  config::CheckpointManifest manifest;
  std::map<std::string, HostTensor> tensors;

  // Tensor by name. Throws heft::Error naming `source` if absent or if its
  // shape differs from `shape` (when given).
  const HostTensor& Get(const std::string& name, const std::string& source,
                        const std::vector<int64_t>& shape = {}) const;
};

// The file format's bytes, and back. ParseCheckpoint verifies like
// ReadCheckpoint; `source` names the bytes in errors.
std::string SerializeCheckpoint(const Checkpoint& checkpoint);
Checkpoint ParseCheckpoint(std::string_view bytes, const std::string& source);
// Magic, version, size and CRC-32 only (no protobuf parse): cheap enough to
// run on every read of a stored blob. Throws heft::Error naming `source`.
void VerifyCheckpointBytes(std::string_view bytes, const std::string& source);
// Verifies like VerifyCheckpointBytes, then parses the manifest alone: the
// tensors are skipped, not copied (the param_server announces each upload's
// phase and iteration without decoding megabytes of weights). Throws
// heft::Error naming `source` if the bytes or the manifest do not parse.
config::CheckpointManifest ParseCheckpointManifest(std::string_view bytes, const std::string& source);

// Temp file, write, fsync, rename, fsync of the directory: readers see the
// old file or the new one, never a part. Throws heft::Error naming the path.
void WriteFileAtomically(const std::string& path, std::string_view bytes);
std::string ReadFileBytes(const std::string& path);

// Writes atomically. Throws heft::Error naming the path on failure.
void WriteCheckpoint(const std::string& path, const Checkpoint& checkpoint);

// Reads and verifies (magic, version, size, CRC-32). Throws heft::Error
// "PATH: checksum mismatch (corrupt checkpoint)" and the like.
Checkpoint ReadCheckpoint(const std::string& path);

// "teacher", "adapter", "student": checkpoint file names, TensorBoard
// folders, logs.
std::string PhaseName(config::TrainConfig::Phase phase);

// "<dir>/<phase>_<iteration 8 digits>.ckpt".
std::string CheckpointPath(const std::string& dir, config::TrainConfig::Phase phase, int64_t iteration);

// The highest-iteration checkpoint of `phase` in `dir`, or "" if none.
std::string LatestCheckpoint(const std::string& dir, config::TrainConfig::Phase phase);

// "<run_dir>/best/<phase>.ckpt": the phase's best checkpoint on its
// validation clips (TrainConfig.validation), kept by `heft train`.
std::string BestCheckpointPath(const std::string& run_dir, config::TrainConfig::Phase phase);

// Removes all but the newest `keep` checkpoints of `phase` in `dir`.
void PruneCheckpoints(const std::string& dir, config::TrainConfig::Phase phase, int keep);

// The git revision of the source tree, or "unknown".
std::string GitRevision();

}  // namespace heft
