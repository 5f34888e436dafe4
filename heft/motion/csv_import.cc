#include "heft/motion/csv_import.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/motion/clip_kinematics.h"

namespace heft {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string Trim(const std::string& s) {
  const size_t a = s.find_first_not_of(" \t\r");
  if (a == std::string::npos) return "";
  const size_t b = s.find_last_not_of(" \t\r");
  return s.substr(a, b - a + 1);
}

// What column `c` (0-based) of a row holds, for messages.
std::string ColumnMeaning(int c, int orientation_cols, const RobotModel& robot) {
  static const char* kPos[] = {"root x", "root y", "root z"};
  if (c < 3) return kPos[c];
  if (c < 3 + orientation_cols) return fmt::format("root orientation value {}", c - 3 + 1);
  return "joint " + robot.joint_names()[c - 3 - orientation_cols];
}

}  // namespace

Clip ImportUnitreeCsv(const std::string& path, const RobotModel& robot, const config::CsvImportConfig& config) {
  if (!(config.fps() > 0.0) || !std::isfinite(config.fps())) {
    ThrowError("{}: CsvImportConfig field fps: {} (must be > 0)", path, config.fps());
  }
  if (!(config.length_scale() > 0.0) || !std::isfinite(config.length_scale())) {
    ThrowError("{}: CsvImportConfig field length_scale: {} (must be > 0)", path, config.length_scale());
  }
  if (config.header_lines() < 0) {
    ThrowError("{}: CsvImportConfig field header_lines: {} (must be >= 0)", path, config.header_lines());
  }
  std::ifstream in(path);
  if (!in) ThrowError("{}: cannot open CSV file", path);

  const int nj = robot.num_joints();
  const int orientation_cols = config.orientation() == config::CsvImportConfig::EULER_XYZ ? 3 : 4;
  const int columns = 3 + orientation_cols + nj;
  const double angle = config.degrees() ? kPi / 180.0 : 1.0;

  Clip clip;
  clip.name = std::filesystem::path(path).stem().string();
  clip.fps = config.fps();
  clip.joint_names = robot.joint_names();
  clip.body_names = robot.keypoint_names();
  std::vector<double> root_pos, root_quat, joint_pos;

  std::string line;
  std::vector<double> row(columns);
  for (int line_no = 1; std::getline(in, line); ++line_no) {
    if (line_no <= config.header_lines()) continue;
    if (Trim(line).empty()) continue;
    // Split on commas and parse each field as a number.
    int count = 0;
    size_t start = 0;
    while (true) {
      const size_t comma = line.find(',', start);
      const std::string field = Trim(line.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
      if (count < columns) {
        const char* begin = field.c_str();
        char* end = nullptr;
        errno = 0;
        const double v = std::strtod(begin, &end);
        if (field.empty() || end != begin + field.size() || errno == ERANGE || !std::isfinite(v)) {
          ThrowError("{}:{}: column {} ({}): '{}' is not a number", path, line_no, count + 1,
                     ColumnMeaning(count, orientation_cols, robot), field);
        }
        row[count] = v;
      }
      ++count;
      if (comma == std::string::npos) break;
      start = comma + 1;
    }
    if (count != columns) {
      ThrowError("{}:{}: expected {} columns, got {} (3 root position, {} orientation, {} joints of robot {})", path,
                 line_no, columns, count, orientation_cols, nj, robot.name());
    }

    for (int i = 0; i < 3; ++i) root_pos.push_back(row[i] * config.length_scale());
    Quat q = Quat::Identity();
    switch (config.orientation()) {
      case config::CsvImportConfig::QUAT_XYZW:
        q = Quat(row[6], row[3], row[4], row[5]);
        break;
      case config::CsvImportConfig::QUAT_WXYZ:
        q = Quat(row[3], row[4], row[5], row[6]);
        break;
      case config::CsvImportConfig::EULER_XYZ: {
        // Extrinsic x, y, z (roll, pitch, yaw): R = Rz(yaw) Ry(pitch) Rx(roll).
        const Eigen::AngleAxisd roll(row[3] * angle, Vec3::UnitX());
        const Eigen::AngleAxisd pitch(row[4] * angle, Vec3::UnitY());
        const Eigen::AngleAxisd yaw(row[5] * angle, Vec3::UnitZ());
        q = Quat(yaw * pitch * roll);
        break;
      }
    }
    const double norm = q.norm();
    if (!(norm > 1e-6)) {
      ThrowError("{}:{}: root orientation quaternion has norm {} (expected a unit quaternion)", path, line_no, norm);
    }
    q.coeffs() /= norm;
    root_quat.insert(root_quat.end(), {q.w(), q.x(), q.y(), q.z()});
    for (int j = 0; j < nj; ++j) joint_pos.push_back(row[3 + orientation_cols + j] * angle);
  }
  if (root_pos.empty()) ThrowError("{}: no data rows (after {} header lines)", path, config.header_lines());

  clip.Allocate(static_cast<int>(root_pos.size() / 3));
  clip.root_pos = std::move(root_pos);
  clip.root_quat = std::move(root_quat);
  clip.joint_pos = std::move(joint_pos);
  ComputeClipKinematics(robot, &clip);
  return clip;
}

Clip ResampleClip(const RobotModel& robot, const Clip& clip, double fps) {
  if (!(fps > 0.0) || !std::isfinite(fps)) ThrowError("clip '{}': resample fps: {} (must be > 0)", clip.name, fps);
  if (clip.num_frames < 1) ThrowError("clip '{}': field num_frames: {} (need at least 1)", clip.name, clip.num_frames);
  const int nj = robot.num_joints();
  const size_t t_in = static_cast<size_t>(clip.num_frames);
  if (clip.root_pos.size() != 3 * t_in || clip.root_quat.size() != 4 * t_in || clip.joint_pos.size() != nj * t_in) {
    ThrowError("clip '{}': root_pos/root_quat/joint_pos sizes {}/{}/{} do not match {} frames of {} joints",
               clip.name, clip.root_pos.size(), clip.root_quat.size(), clip.joint_pos.size(), t_in, nj);
  }

  Clip out;
  out.name = clip.name;
  out.fps = fps;
  out.joint_names = robot.joint_names();
  out.body_names = robot.keypoint_names();
  // Frames at k / fps for every k whose time lies inside the clip.
  const int frames = static_cast<int>(std::floor(clip.duration_s() * fps + 1e-9)) + 1;
  out.Allocate(frames);
  for (int k = 0; k < frames; ++k) {
    const double s = std::min(k * clip.fps / fps, static_cast<double>(clip.num_frames - 1));
    const int i0 = std::min(static_cast<int>(std::floor(s)), clip.num_frames - 1);
    const int i1 = std::min(i0 + 1, clip.num_frames - 1);
    const double a = s - i0;
    for (int i = 0; i < 3; ++i) {
      out.root_pos[3 * k + i] = (1.0 - a) * clip.root_pos[3 * i0 + i] + a * clip.root_pos[3 * i1 + i];
    }
    const Quat q = QuatFromWxyz(&clip.root_quat[4 * i0]).normalized().slerp(
        a, QuatFromWxyz(&clip.root_quat[4 * i1]).normalized());
    QuatToWxyz(q, &out.root_quat[4 * k]);
    for (int j = 0; j < nj; ++j) {
      out.joint_pos[k * nj + j] = (1.0 - a) * clip.joint_pos[i0 * nj + j] + a * clip.joint_pos[i1 * nj + j];
    }
  }
  ComputeClipKinematics(robot, &out);
  return out;
}

}  // namespace heft
