#include "heft/eval/recording.h"

#include "heft/eval/csv.h"

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/rl/checkpoint.h"

namespace heft {
namespace {

constexpr const char* kFixedHeader =
    "rollout,motion,segment,repeat,load_kg,start_frame,horizon,completed,frame,root_x,root_y,root_z,root_qw,root_qx,root_qy,"
    "root_qz,force_l_x,force_l_y,force_l_z,force_r_x,force_r_y,force_r_z";
constexpr int kFixedFields = 22;

std::string Header(int num_joints) {
  std::string h = kFixedHeader;
  for (int j = 0; j < num_joints; ++j) h += fmt::format(",j{}", j);
  return h;
}

}  // namespace

std::string RecordedRolloutsCsv(const std::vector<RolloutTrace>& rollouts) {
  const int nj = rollouts.empty() ? 0 : rollouts.front().num_joints;
  std::string out = Header(nj) + "\n";
  for (size_t i = 0; i < rollouts.size(); ++i) {
    const RolloutTrace& r = rollouts[i];
    r.Validate();
    const int frames = r.evaluated_frames() + 1;
    if (r.num_joints != nj || r.joint_pos.empty() || r.wrist_force.empty()) {
      ThrowError("recorded rollouts: rollout {} ('{}' segment {}): no playback arrays for {} joints: expected "
                 "joint_pos and wrist_force on every frame (RunRollouts records them)",
                 i, r.motion, r.segment, nj);
    }
    if (r.motion.find_first_of(",\"\n\r") != std::string::npos) {
      ThrowError("recorded rollouts: motion '{}': expected no comma, quote or newline", r.motion);
    }
    for (int t = 0; t < frames; ++t) {
      const double* p = &r.root_pos[3 * t];
      const double* q = &r.root_quat[4 * t];
      const double* f = &r.wrist_force[6 * t];
      out += fmt::format("{},{},{},{},{},{},{},{},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.4f},{:.4f},"
                         "{:.4f},{:.4f},{:.4f},{:.4f}",
                         i, r.motion, r.segment, r.repeat, r.load_kg, r.start_frame, r.horizon,
                         r.completed ? 1 : 0, t, p[0],
                         p[1], p[2], q[0], q[1], q[2], q[3], f[0], f[1], f[2], f[3], f[4], f[5]);
      for (int j = 0; j < nj; ++j) out += fmt::format(",{:.6f}", r.joint_pos[static_cast<size_t>(t) * nj + j]);
      out += '\n';
    }
  }
  return out;
}

std::vector<RolloutTrace> ParseRecordedRollouts(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line) || line.rfind(kFixedHeader, 0) != 0) {
    ThrowError("{}: line 1: expected a recorded_rollouts.csv header starting '{}'", source, kFixedHeader);
  }
  const int nj = static_cast<int>(eval_csv::SplitFields(line).size()) - kFixedFields;
  if (line != Header(nj)) ThrowError("{}: line 1: joint columns: expected j0..j{}", source, nj - 1);
  std::vector<RolloutTrace> out;
  int number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    const auto f = eval_csv::SplitFields(line);
    if (static_cast<int>(f.size()) != kFixedFields + nj) {
      ThrowError("{}: line {}: {} fields: expected {}", source, number, f.size(), kFixedFields + nj);
    }
    auto num = [&](int i) { return eval_csv::Number(f, i, source, number); };
    const int rollout = static_cast<int>(num(0));
    const int frame = static_cast<int>(num(8));
    if (frame == 0) {
      if (rollout != static_cast<int>(out.size())) {
        ThrowError("{}: line {}: rollout {}: expected rollout {} to start here", source, number, rollout, out.size());
      }
      RolloutTrace r;
      r.motion = f[1];
      r.segment = static_cast<int>(num(2));
      r.repeat = static_cast<int>(num(3));
      r.load_kg = num(4);
      r.start_frame = static_cast<int>(num(5));
      r.horizon = static_cast<int>(num(6));
      r.completed = num(7) != 0;
      r.num_joints = nj;
      out.push_back(std::move(r));
    }
    if (out.empty() || rollout != static_cast<int>(out.size()) - 1 ||
        frame != static_cast<int>(out.back().root_pos.size() / 3)) {
      ThrowError("{}: line {}: rollout {} frame {}: frames out of order", source, number, rollout, frame);
    }
    RolloutTrace& r = out.back();
    for (int k = 0; k < 3; ++k) r.root_pos.push_back(num(9 + k));
    for (int k = 0; k < 4; ++k) r.root_quat.push_back(num(12 + k));
    for (int k = 0; k < 6; ++k) r.wrist_force.push_back(num(16 + k));
    for (int j = 0; j < nj; ++j) r.joint_pos.push_back(num(kFixedFields + j));
  }
  return out;
}

std::string RecordingManifestText(const RecordingManifest& m) {
  return fmt::format("robot={}\nmotions={}\nsplit={}\n", m.robot, m.motions, m.split);
}

RecordingManifest ParseRecordingManifest(const std::string& text, const std::string& source) {
  RecordingManifest m;
  std::istringstream in(text);
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    const size_t eq = line.find('=');
    if (eq == std::string::npos) ThrowError("{}: line {} '{}': expected key=value", source, number, line);
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    if (key == "robot") {
      m.robot = value;
    } else if (key == "motions") {
      m.motions = value;
    } else if (key == "split") {
      m.split = value;
    } else {
      ThrowError("{}: line {}: key '{}': expected robot, motions or split", source, number, key);
    }
  }
  if (m.robot.empty()) ThrowError("{}: robot: missing", source);
  if (m.motions.empty()) ThrowError("{}: motions: missing", source);
  return m;
}

void WriteRecording(const std::string& dir, const RecordingManifest& manifest,
                    const std::vector<RolloutTrace>& rollouts) {
  std::filesystem::create_directories(dir);
  WriteFileAtomically(dir + "/recorded_rollouts.csv", RecordedRolloutsCsv(rollouts));
  WriteFileAtomically(dir + "/recording.txt", RecordingManifestText(manifest));
}

}  // namespace heft
