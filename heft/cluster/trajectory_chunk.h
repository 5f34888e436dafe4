// Trajectory chunks (cluster.proto TrajectoryChunk): what a rollout worker
// sends and what the learner accepts. The schema pins a chunk to one
// robot, one env config and one set of observation layouts, so a chunk
// from a worker started with another config is rejected, not trained on.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "heft/cluster.pb.h"
#include "heft/rl/rma_learner.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/observation_layout.h"
#include "heft/train.pb.h"

namespace heft::cluster {

struct ChunkSchema {
  std::string robot;
  std::string config_fingerprint;  // robot spec + env config (less per-worker fields)
  std::string layout_fingerprint;  // the four observation layouts + joints
  int steps = 0;
  int envs = 0;
  LearnerDims dims;
  // Critic columns beyond [teacher, privileged] (the chunk sends only these).
  int critic_extra_dim() const { return dims.critic_obs - dims.teacher_obs - dims.privileged_obs; }
};

// CRC-32 (hex) of the robot spec and the env config with the fields that
// may differ between workers (num_envs, num_threads, seed) cleared.
std::string ConfigFingerprint(const config::EnvConfig& env, const RobotModel& robot);
std::string LayoutFingerprint(const EnvObsLayouts& layouts, int num_joints);
ChunkSchema MakeChunkSchema(const config::EnvConfig& env, const RobotModel& robot, const EnvObsLayouts& layouts,
                            int steps, int envs);

// Worker side: fills a chunk step by step into its preallocated byte
// fields (no per-step allocation beyond the time-out rows).
class ChunkBuilder {
 public:
  explicit ChunkBuilder(const ChunkSchema& schema);

  // Starts a new chunk (identity and version fields set by the caller via
  // chunk()). `student_stats_only`: send the student observation's column
  // sums instead of its rows (the TEACHER phase).
  void Begin(bool student_stats_only = false);
  // Step t's inputs (raw observations [envs][dim] before the step) and the
  // policy's outputs for them.
  void RecordInputs(int t, const ObsBatch& obs, const float* actions, const float* log_prob);
  // Step t's results. final_critic: rows valid for envs whose episode ended.
  void RecordResults(int t, const float* rewards, const uint8_t* terminated, const uint8_t* truncated,
                     const float* final_critic);
  void RecordLast(const float* critic);

  TrajectoryChunk& chunk() { return chunk_; }

 private:
  ChunkSchema schema_;
  TrajectoryChunk chunk_;
  bool student_stats_only_ = false;
  std::vector<double> student_sum_, student_sum_sq_;
};

// What the learner keeps of a validated chunk: the segment and the arrays
// rebuilt from the wire form (the full critic rows).
struct ChunkArrays {
  std::vector<float> critic;
};

// Learner side: "" when `chunk` fits `schema` (sizes of every array
// included), else why not. On success `segment` points into the chunk's
// bytes and into `arrays` (valid while both live).
std::string ValidateChunk(const TrajectoryChunk& chunk, const ChunkSchema& schema, RolloutSegment* segment,
                          ChunkArrays* arrays);

}  // namespace heft::cluster
