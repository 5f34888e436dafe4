// A LaFAN1-style BVH made from a CMU motion, for the retarget tests: the
// Ubisoft skeleton's 22 joint names and tree (Hips, LeftUpLeg, LeftLeg,
// LeftFoot, LeftToe, Spine, Spine1, Spine2, Neck, Head, LeftShoulder,
// LeftArm, LeftForeArm, LeftHand, and the right side; End Sites on toes,
// head and hands), Y-up, centimetres, 30 fps, "Zrotation Yrotation
// Xrotation" channels, CRLF line endings (and a space before them on the
// frame lines), End Sites at their joints, the root OFFSET at the first
// frame's position, and a rest pose that is not upright: every bone lies
// along its parent's local +x, as the Ubisoft skeleton's do, so with zero
// rotations the skeleton is a horizontal line.
//
// Each joint takes the position of a CMU joint (LeftUpLeg <- LeftHip,
// Spine <- Chest, LeftArm <- LeftShoulder, LeftHand_end <- LFingers, ...)
// or a point between two (Spine1, the clavicles);
// bone lengths are the CMU ones averaged over the clip. Rotations: Hips and
// Spine2 (three children each) take the frame of their main child's
// direction and the left-right line of the side children; every other joint
// swings its frame onto its bone's direction (no twist).
#pragma once

#include <cmath>
#include <functional>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "heft/common/math.h"
#include "heft/motion/human_motion.h"

namespace heft::testing {

struct Lafan1Joint {
  const char* name;
  const char* parent;  // "" for the root
  // Its position: CMU joint `cmu`, or `at` of the way from it to `cmu_to`
  // (CMU's lowerback, lowerneck and collars sit on their parents, so the
  // spine and the clavicles are placed between CMU joints).
  const char* cmu;
  const char* cmu_to = nullptr;
  double at = 0.0;
};

inline const std::vector<Lafan1Joint>& Lafan1Skeleton() {
  static const std::vector<Lafan1Joint> joints = {
      {"Hips", "", "Hips"},
      {"LeftUpLeg", "Hips", "LeftHip"},
      {"LeftLeg", "LeftUpLeg", "LeftKnee"},
      {"LeftFoot", "LeftLeg", "LeftAnkle"},
      {"LeftToe", "LeftFoot", "LeftToe"},
      {"LeftToe_end", "LeftToe", "LeftToe_end"},
      {"RightUpLeg", "Hips", "RightHip"},
      {"RightLeg", "RightUpLeg", "RightKnee"},
      {"RightFoot", "RightLeg", "RightAnkle"},
      {"RightToe", "RightFoot", "RightToe"},
      {"RightToe_end", "RightToe", "RightToe_end"},
      {"Spine", "Hips", "Chest"},
      {"Spine1", "Spine", "Chest", "Chest2", 0.5},
      {"Spine2", "Spine1", "Chest2"},
      {"Neck", "Spine2", "Neck"},
      {"Head", "Neck", "Head"},
      {"Head_end", "Head", "Head_end"},
      {"LeftShoulder", "Spine2", "Chest2", "LeftShoulder", 0.3},
      {"LeftArm", "LeftShoulder", "LeftShoulder"},
      {"LeftForeArm", "LeftArm", "LeftElbow"},
      {"LeftHand", "LeftForeArm", "LeftWrist"},
      {"LeftHand_end", "LeftHand", "LFingers"},
      {"RightShoulder", "Spine2", "Chest2", "RightShoulder", 0.3},
      {"RightArm", "RightShoulder", "RightShoulder"},
      {"RightForeArm", "RightArm", "RightElbow"},
      {"RightHand", "RightForeArm", "RightWrist"},
      {"RightHand_end", "RightHand", "RFingers"},
  };
  return joints;
}

// `cmu` as BvhToHumanMotion gives it (heft axes: z up, metres), resampled to
// 30 fps by the caller. Returns the BVH text.
inline std::string Lafan1StyleBvh(const HumanMotion& cmu) {
  const auto& sk = Lafan1Skeleton();
  const int nj = static_cast<int>(sk.size());
  std::map<std::string, int> index;
  for (int j = 0; j < nj; ++j) index[sk[j].name] = j;
  std::vector<int> parent(nj, -1), source(nj), source_to(nj, -1);
  std::vector<std::vector<int>> children(nj);
  for (int j = 0; j < nj; ++j) {
    if (*sk[j].parent) {
      parent[j] = index.at(sk[j].parent);
      children[parent[j]].push_back(j);
    }
    source[j] = cmu.JointIndex(sk[j].cmu);
    if (source[j] < 0) throw std::runtime_error(std::string("CMU motion lacks ") + sk[j].cmu);
    if (sk[j].cmu_to != nullptr) {
      source_to[j] = cmu.JointIndex(sk[j].cmu_to);
      if (source_to[j] < 0) throw std::runtime_error(std::string("CMU motion lacks ") + sk[j].cmu_to);
    }
  }
  // heft (x forward, y left, z up) -> BVH file (y up, facing +z, left +x),
  // in centimetres: file = C^T heft, (x, y, z)_file = (y, z, x)_heft.
  Mat3 c;
  c << 0, 0, 1, 1, 0, 0, 0, 1, 0;
  const int frames = cmu.num_frames;
  auto pos = [&](int f, int j) {
    Vec3 p = Vec3From(cmu.Position(f, source[j]));
    if (source_to[j] >= 0) p += sk[j].at * (Vec3From(cmu.Position(f, source_to[j])) - p);
    return Vec3(100.0 * (c.transpose() * p));
  };
  // Bone lengths: the clip's mean.
  std::vector<double> length(nj, 0.0);
  for (int j = 1; j < nj; ++j) {
    for (int f = 0; f < frames; ++f) length[j] += (pos(f, j) - pos(f, parent[j])).norm();
    length[j] /= frames;
  }
  const int hips = index.at("Hips"), spine2 = index.at("Spine2");
  // A frame from a main direction (its x) and a left-right line.
  auto frame_of = [](const Vec3& main, const Vec3& lateral) {
    Mat3 r;
    const Vec3 x = main.normalized();
    const Vec3 y = (lateral - lateral.dot(x) * x).normalized();
    r.col(0) = x;
    r.col(1) = y;
    r.col(2) = x.cross(y);
    return r;
  };
  struct Split {
    int main, left, right;
  };
  const std::map<int, Split> splits = {
      {hips, {index.at("Spine"), index.at("LeftUpLeg"), index.at("RightUpLeg")}},
      {spine2, {index.at("Neck"), index.at("LeftShoulder"), index.at("RightShoulder")}}};
  // Offsets: along the parent's +x, except the side children of a split
  // joint, which keep their first-frame place in its frame.
  std::vector<Vec3> offset(nj, Vec3::Zero());
  for (int j = 1; j < nj; ++j) offset[j] = Vec3(length[j], 0, 0);
  for (const auto& [j, s] : splits) {
    const Mat3 r0 = frame_of(pos(0, s.main) - pos(0, j), pos(0, s.left) - pos(0, s.right));
    for (int side : {s.left, s.right}) offset[side] = r0.transpose() * (pos(0, side) - pos(0, j));
    offset[s.main] = Vec3(length[s.main], 0, 0);
  }

  std::string out = "HIERARCHY\r\n";
  // The tree, depth first in skeleton order.
  std::function<void(int, int)> write = [&](int j, int depth) {
    const std::string pad(static_cast<size_t>(depth) * 2, ' ');
    const bool end = children[j].empty();
    const Vec3& o = offset[j];
    if (end) {
      // LaFAN1's End Sites sit on their joints.
      out += pad + "End Site\r\n" + pad + "{\r\n" + pad + "  OFFSET 0.000000 0.000000 0.000000\r\n" + pad + "}\r\n";
      return;
    }
    // LaFAN1's root OFFSET is the first frame's position (its position
    // channels give the root's position).
    const Vec3 shown = j == hips ? pos(0, hips) : o;
    out += pad + (j == hips ? "ROOT " : "JOINT ") + sk[j].name + "\r\n" + pad + "{\r\n";
    out += pad + fmt::format("  OFFSET {:.6f} {:.6f} {:.6f}\r\n", shown[0], shown[1], shown[2]);
    out += pad + (j == hips ? "  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation\r\n"
                            : "  CHANNELS 3 Zrotation Yrotation Xrotation\r\n");
    for (int k : children[j]) write(k, depth + 1);
    out += pad + "}\r\n";
  };
  write(hips, 0);
  out += fmt::format("MOTION\r\nFrames: {}\r\nFrame Time: 0.0333333\r\n", frames);

  std::vector<Mat3> world(nj);
  for (int f = 0; f < frames; ++f) {
    for (int j = 0; j < nj; ++j) {
      if (children[j].empty()) continue;
      const auto split = splits.find(j);
      if (split != splits.end()) {
        const Split& s = split->second;
        world[j] = frame_of(pos(f, s.main) - pos(f, j), pos(f, s.left) - pos(f, s.right));
      } else {
        // Swing so that +x points along this bone: the parent's frame in
        // the first frame, then the joint's own previous frame (the least
        // rotation per frame, so the twist is continuous and the importer's
        // slerp between frames stays on the motion; a thigh hangs almost
        // opposite the hips' +x, where a swing from the parent's frame
        // would flip its twist between frames).
        const Mat3 pr = f == 0 ? world[parent[j]] : world[j];
        const Vec3 from = pr.col(0), to = (pos(f, children[j][0]) - pos(f, j)).normalized();
        world[j] = Quat::FromTwoVectors(from, to).toRotationMatrix() * pr;
      }
    }
    const Vec3 root = pos(f, hips);
    std::string line = fmt::format("{:.6f} {:.6f} {:.6f}", root[0], root[1], root[2]);
    for (int j = 0; j < nj; ++j) {
      if (children[j].empty()) continue;
      const Mat3 local = parent[j] < 0 ? world[j] : Mat3(world[parent[j]].transpose() * world[j]);
      // R = Rz(a) Ry(b) Rx(c): the channels' order, intrinsic.
      const Vec3 zyx = local.eulerAngles(2, 1, 0) * (180.0 / M_PI);
      line += fmt::format(" {:.6f} {:.6f} {:.6f}", zyx[0], zyx[1], zyx[2]);
    }
    out += line + " \r\n";  // LaFAN1's lines end in a space
  }
  return out;
}

}  // namespace heft::testing
