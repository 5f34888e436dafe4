// Helpers for the param_store / param_server tests: checkpoint bytes with
// seeded random tensors, and byte surgery on files.
#pragma once

#include <cstdint>
#include <fstream>
#include <string>

#include "heft/cluster.pb.h"
#include "heft/common/rng.h"
#include "heft/rl/checkpoint.h"

namespace heft::testing {

// A checkpoint file's bytes: a student-phase manifest (robot "g1",
// `iteration`, frames = 1000 * iteration) and about `floats` seeded random
// float32 values in two tensors. Distinct seeds give distinct bytes.
inline std::string MakeCheckpointBlob(int64_t iteration, size_t floats, uint64_t seed) {
  Checkpoint c;
  c.manifest.set_robot("g1");
  c.manifest.set_phase(config::TrainConfig::STUDENT);
  c.manifest.set_iteration(iteration);
  c.manifest.set_frames(1000 * iteration);
  c.manifest.set_student_layout("test[1]@0");
  Rng rng(seed, 0);
  const int64_t rows = static_cast<int64_t>(floats / 64 + 1);
  HostTensor w{{rows, 64}, {}};
  for (int64_t i = 0; i < w.numel(); ++i) w.data.push_back(static_cast<float>(rng.Normal()));
  HostTensor b{{64}, {}};
  for (int i = 0; i < 64; ++i) b.data.push_back(static_cast<float>(rng.Uniform(-1, 1)));
  c.tensors["student_actor.0.weight"] = std::move(w);
  c.tensors["student_actor.0.bias"] = std::move(b);
  return SerializeCheckpoint(c);
}

// A request for `version` (0: the latest) as ParamClient writes it; write it keyed by `requester`.
inline std::string RequestBytes(const std::string& requester, int64_t version, uint64_t nonce) {
  cluster::ParamRequest r;
  r.set_requester(requester);
  r.set_version(version);
  r.set_nonce(nonce);
  return r.SerializeAsString();
}

// Flips every bit of the byte at `offset` of the file at `path`.
inline void FlipByte(const std::string& path, std::streamoff offset) {
  std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
  f.seekg(offset);
  const char c = static_cast<char>(f.get());
  f.seekp(offset);
  f.put(static_cast<char>(~c));
}

}  // namespace heft::testing
