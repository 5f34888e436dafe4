#include "heft/cluster/trajectory_chunk.h"

#include <cmath>
#include <cstring>

#include "fmt/format.h"
#include "heft/common/checksum.h"
#include "heft/rl/rollout_buffer.h"
#include "heft/sim/rewards.h"

namespace heft::cluster {
namespace {

std::string Hex(uint32_t v) { return fmt::format("{:08x}", v); }

void Resize(std::string* field, size_t values, size_t value_bytes) { field->assign(values * value_bytes, '\0'); }

char* At(std::string* field, size_t offset_values, size_t value_bytes) {
  return field->data() + offset_values * value_bytes;
}

// Checks one float array's byte size.
bool SizeIs(const std::string& field, int64_t values, size_t value_bytes, const char* name, std::string* why) {
  const size_t want = static_cast<size_t>(values) * value_bytes;
  if (field.size() == want) return true;
  *why = fmt::format("field {}: {} bytes, expected {} (truncated or wrong shape)", name, field.size(), want);
  return false;
}

const float* Floats(const std::string& field) { return reinterpret_cast<const float*>(field.data()); }

}  // namespace

std::string ConfigFingerprint(const config::EnvConfig& env, const RobotModel& robot) {
  config::EnvConfig shared = env;
  shared.clear_num_envs();
  shared.clear_num_threads();
  shared.clear_seed();
  shared.clear_robot();  // a path; the spec itself is hashed below
  std::string bytes;
  shared.SerializeToString(&bytes);
  std::string spec;
  robot.spec().SerializeToString(&spec);
  return Hex(Crc32(bytes + spec));
}

std::string LayoutFingerprint(const EnvObsLayouts& l, int num_joints) {
  const std::string all = l.student.Describe() + "|" + l.teacher.Describe() + "|" + l.privileged.Describe() + "|" +
                          l.critic.Describe() + "|" + std::to_string(num_joints);
  return Hex(Crc32(all));
}

ChunkSchema MakeChunkSchema(const config::EnvConfig& env, const RobotModel& robot, const EnvObsLayouts& layouts,
                            int steps, int envs) {
  ChunkSchema s;
  s.robot = robot.name();
  s.config_fingerprint = ConfigFingerprint(env, robot);
  s.layout_fingerprint = LayoutFingerprint(layouts, robot.num_joints());
  s.steps = steps;
  s.envs = envs;
  s.dims.teacher_obs = layouts.teacher.dim();
  s.dims.student_obs = layouts.student.dim();
  s.dims.privileged_obs = layouts.privileged.dim();
  s.dims.critic_obs = layouts.critic.dim();
  s.dims.actions = robot.num_joints();
  s.dims.encoder_hidden_inputs = EncoderHiddenColumns(layouts);
  return s;
}

ChunkBuilder::ChunkBuilder(const ChunkSchema& schema) : schema_(schema) { Begin(); }

void ChunkBuilder::Begin(bool student_stats_only) {
  auto& c = chunk_;
  student_stats_only_ = student_stats_only && schema_.dims.student_obs > 0;
  const auto& d = schema_.dims;
  const size_t rows = static_cast<size_t>(schema_.steps) * schema_.envs, f = sizeof(float);
  c.Clear();
  c.set_robot(schema_.robot);
  c.set_config_fingerprint(schema_.config_fingerprint);
  c.set_layout_fingerprint(schema_.layout_fingerprint);
  c.set_steps(schema_.steps);
  c.set_envs(schema_.envs);
  c.set_teacher_dim(d.teacher_obs);
  c.set_student_dim(d.student_obs);
  c.set_privileged_dim(d.privileged_obs);
  c.set_critic_dim(d.critic_obs);
  c.set_action_dim(d.actions);
  Resize(c.mutable_teacher_obs(), rows * d.teacher_obs, f);
  if (student_stats_only_) {
    student_sum_.assign(d.student_obs, 0.0);
    student_sum_sq_.assign(d.student_obs, 0.0);
  } else {
    Resize(c.mutable_student_obs(), rows * d.student_obs, f);
  }
  Resize(c.mutable_privileged_obs(), rows * d.privileged_obs, f);
  c.set_critic_extras_only(true);
  Resize(c.mutable_critic_obs(), rows * schema_.critic_extra_dim(), f);
  Resize(c.mutable_actions(), rows * d.actions, f);
  Resize(c.mutable_log_prob(), rows, f);
  Resize(c.mutable_rewards(), rows, f);
  Resize(c.mutable_terminated(), rows, 1);
  Resize(c.mutable_truncated(), rows, 1);
  Resize(c.mutable_last_critic_obs(), static_cast<size_t>(schema_.envs) * d.critic_obs, f);
  for (int k = 0; k < kNumRewardTerms; ++k) c.add_reward_term_sums(0.0);
}

void ChunkBuilder::RecordInputs(int t, const ObsBatch& obs, const float* actions, const float* log_prob) {
  auto& c = chunk_;
  const auto& d = schema_.dims;
  const size_t n = schema_.envs, row0 = static_cast<size_t>(t) * n, f = sizeof(float);
  auto copy = [&](std::string* field, const float* src, int dim) {
    if (dim > 0) std::memcpy(At(field, row0 * dim, f), src, n * dim * f);
  };
  copy(c.mutable_teacher_obs(), obs.teacher, d.teacher_obs);
  if (student_stats_only_) {
    AddColumnSums(obs.student, n, d.student_obs, student_sum_.data(), student_sum_sq_.data());
  } else {
    copy(c.mutable_student_obs(), obs.student, d.student_obs);
  }
  copy(c.mutable_privileged_obs(), obs.privileged, d.privileged_obs);
  // Critic rows are [teacher, privileged, extras]: only the extras travel.
  const int extra = schema_.critic_extra_dim(), skip = d.teacher_obs + d.privileged_obs;
  for (size_t i = 0; i < n; ++i) {
    std::memcpy(At(c.mutable_critic_obs(), (row0 + i) * extra, f), obs.critic + i * d.critic_obs + skip, extra * f);
  }
  copy(c.mutable_actions(), actions, d.actions);
  copy(c.mutable_log_prob(), log_prob, 1);
}

void ChunkBuilder::RecordResults(int t, const float* rewards, const uint8_t* terminated, const uint8_t* truncated,
                                 const float* final_critic) {
  auto& c = chunk_;
  const int n = schema_.envs, dc = schema_.dims.critic_obs;
  const size_t row0 = static_cast<size_t>(t) * n;
  std::memcpy(At(c.mutable_rewards(), row0, sizeof(float)), rewards, n * sizeof(float));
  std::memcpy(At(c.mutable_terminated(), row0, 1), terminated, n);
  std::memcpy(At(c.mutable_truncated(), row0, 1), truncated, n);
  for (int i = 0; i < n; ++i) {
    if (truncated[i] && !terminated[i]) {
      c.add_final_index(static_cast<int32_t>(row0 + i));
      c.mutable_final_critic_obs()->append(reinterpret_cast<const char*>(final_critic + static_cast<size_t>(i) * dc),
                                           dc * sizeof(float));
    }
  }
}

void ChunkBuilder::RecordLast(const float* critic) {
  std::memcpy(chunk_.mutable_last_critic_obs()->data(), critic,
              static_cast<size_t>(schema_.envs) * schema_.dims.critic_obs * sizeof(float));
  if (student_stats_only_) {
    chunk_.set_student_sum(std::string(reinterpret_cast<const char*>(student_sum_.data()), student_sum_.size() * 8));
    chunk_.set_student_sum_sq(
        std::string(reinterpret_cast<const char*>(student_sum_sq_.data()), student_sum_sq_.size() * 8));
  }
}

std::string ValidateChunk(const TrajectoryChunk& c, const ChunkSchema& s, RolloutSegment* seg, ChunkArrays* arrays) {
  if (c.robot() != s.robot) return fmt::format("field robot: '{}', this learner trains '{}'", c.robot(), s.robot);
  if (c.config_fingerprint() != s.config_fingerprint) {
    return fmt::format("field config_fingerprint: '{}', this learner's robot/env config is '{}' (unknown robot config)",
                       c.config_fingerprint(), s.config_fingerprint);
  }
  if (c.layout_fingerprint() != s.layout_fingerprint) {
    return fmt::format("field layout_fingerprint: '{}', this learner's observation layout is '{}'",
                       c.layout_fingerprint(), s.layout_fingerprint);
  }
  const auto& d = s.dims;
  const std::pair<const char*, std::pair<int, int>> dims[] = {
      {"teacher_dim", {c.teacher_dim(), d.teacher_obs}},    {"student_dim", {c.student_dim(), d.student_obs}},
      {"privileged_dim", {c.privileged_dim(), d.privileged_obs}}, {"critic_dim", {c.critic_dim(), d.critic_obs}},
      {"action_dim", {c.action_dim(), d.actions}},          {"steps", {c.steps(), s.steps}},
      {"envs", {c.envs(), s.envs}}};
  for (const auto& [name, pair] : dims) {
    if (pair.first != pair.second) return fmt::format("field {}: {}, expected {}", name, pair.first, pair.second);
  }
  const int64_t rows = static_cast<int64_t>(s.steps) * s.envs;
  const size_t f = sizeof(float);
  std::string why;
  const bool student_stats = d.student_obs > 0 && c.student_obs().empty() && !c.student_sum().empty();
  if (student_stats) {
    if (!SizeIs(c.student_sum(), d.student_obs, 8, "student_sum", &why) ||
        !SizeIs(c.student_sum_sq(), d.student_obs, 8, "student_sum_sq", &why)) {
      return why;
    }
    // NaN sums would poison the student normalizer for every later phase.
    const auto* s1 = reinterpret_cast<const double*>(c.student_sum().data());
    const auto* s2 = reinterpret_cast<const double*>(c.student_sum_sq().data());
    for (int j = 0; j < d.student_obs; ++j) {
      if (!std::isfinite(s1[j]) || !std::isfinite(s2[j]) || s2[j] < 0) {
        return fmt::format("field student_sum / student_sum_sq: bad value at column {}", j);
      }
    }
  }
  const int critic_cols = c.critic_extras_only() ? s.critic_extra_dim() : d.critic_obs;
  if (!SizeIs(c.teacher_obs(), rows * d.teacher_obs, f, "teacher_obs", &why) ||
      (!student_stats && !SizeIs(c.student_obs(), rows * d.student_obs, f, "student_obs", &why)) ||
      !SizeIs(c.privileged_obs(), rows * d.privileged_obs, f, "privileged_obs", &why) ||
      !SizeIs(c.critic_obs(), rows * critic_cols, f, "critic_obs", &why) ||
      !SizeIs(c.actions(), rows * d.actions, f, "actions", &why) ||
      !SizeIs(c.log_prob(), rows, f, "log_prob", &why) ||
      !SizeIs(c.rewards(), rows, f, "rewards", &why) || !SizeIs(c.terminated(), rows, 1, "terminated", &why) ||
      !SizeIs(c.truncated(), rows, 1, "truncated", &why) ||
      !SizeIs(c.final_critic_obs(), static_cast<int64_t>(c.final_index_size()) * d.critic_obs, f, "final_critic_obs",
              &why) ||
      !SizeIs(c.last_critic_obs(), static_cast<int64_t>(s.envs) * d.critic_obs, f, "last_critic_obs", &why)) {
    return why;
  }
  // Exactly the time-out rows (truncated, not terminated), each once: a
  // missing one would lose its bootstrap, a duplicate would add it twice.
  {
    std::vector<uint8_t> seen(static_cast<size_t>(rows), 0);
    for (int k = 0; k < c.final_index_size(); ++k) {
      const int64_t idx = c.final_index(k);
      if (idx < 0 || idx >= rows) return fmt::format("field final_index[{}]: {} outside [0, {})", k, idx, rows);
      if (seen[idx]++) return fmt::format("field final_index[{}]: row {} listed twice", k, idx);
    }
    const auto* term = reinterpret_cast<const uint8_t*>(c.terminated().data());
    const auto* trunc = reinterpret_cast<const uint8_t*>(c.truncated().data());
    for (int64_t i = 0; i < rows; ++i) {
      if ((trunc[i] && !term[i]) != (seen[i] != 0)) {
        return fmt::format("field final_index: row {} is {}a time-out but is {}listed", i, seen[i] ? "not " : "",
                           seen[i] ? "" : "not ");
      }
    }
  }
  // Non-finite values would poison the normalizers and the networks.
  auto finite = [&](const std::string& field, const char* name) {
    const float* p = Floats(field);
    const size_t count = field.size() / f;
    for (size_t i = 0; i < count; ++i) {
      if (!std::isfinite(p[i])) {
        why = fmt::format("field {}: non-finite value at {}", name, i);
        return false;
      }
    }
    return true;
  };
  if (!finite(c.rewards(), "rewards") || !finite(c.actions(), "actions") || !finite(c.log_prob(), "log_prob") ||
      !finite(c.critic_obs(), "critic_obs") || !finite(c.teacher_obs(), "teacher_obs") ||
      !finite(c.privileged_obs(), "privileged_obs") || !finite(c.student_obs(), "student_obs") ||
      !finite(c.last_critic_obs(), "last_critic_obs") || !finite(c.final_critic_obs(), "final_critic_obs")) {
    return why;
  }
  const float* critic = Floats(c.critic_obs());
  if (c.critic_extras_only()) {
    // Rebuild the critic rows: [teacher, privileged, extras].
    arrays->critic.resize(static_cast<size_t>(rows) * d.critic_obs);
    const float* t = Floats(c.teacher_obs());
    const float* p = Floats(c.privileged_obs());
    const int extra = s.critic_extra_dim();
    for (int64_t i = 0; i < rows; ++i) {
      float* dst = arrays->critic.data() + i * d.critic_obs;
      std::memcpy(dst, t + i * d.teacher_obs, d.teacher_obs * f);
      std::memcpy(dst + d.teacher_obs, p + i * d.privileged_obs, d.privileged_obs * f);
      std::memcpy(dst + d.teacher_obs + d.privileged_obs, critic + i * extra, extra * f);
    }
    critic = arrays->critic.data();
  }
  RolloutSegment r;
  r.steps = s.steps;
  r.envs = s.envs;
  r.teacher = Floats(c.teacher_obs());
  r.student = d.student_obs > 0 && !student_stats ? Floats(c.student_obs()) : nullptr;
  if (student_stats) {
    r.student_sum = reinterpret_cast<const double*>(c.student_sum().data());
    r.student_sum_sq = reinterpret_cast<const double*>(c.student_sum_sq().data());
  }
  r.privileged = d.privileged_obs > 0 ? Floats(c.privileged_obs()) : nullptr;
  r.critic = critic;
  r.actions = Floats(c.actions());
  r.log_prob = Floats(c.log_prob());
  r.rewards = Floats(c.rewards());
  r.terminated = reinterpret_cast<const uint8_t*>(c.terminated().data());
  r.truncated = reinterpret_cast<const uint8_t*>(c.truncated().data());
  r.final_index = c.final_index().data();
  r.num_final = c.final_index_size();
  r.final_critic = Floats(c.final_critic_obs());
  r.last_critic = Floats(c.last_critic_obs());
  *seg = r;
  return "";
}

}  // namespace heft::cluster
