// Small rigid-body math helpers on MuJoCo conventions: quaternions are
// (w, x, y, z), rotation matrices row-major, frames x fwd, y left, z up.
#pragma once

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace heft {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;
using Quat = Eigen::Quaterniond;

// Quaternion from a MuJoCo (w, x, y, z) array.
inline Quat QuatFromWxyz(const double* q) { return Quat(q[0], q[1], q[2], q[3]); }
inline void QuatToWxyz(const Quat& q, double* out) {
  out[0] = q.w();
  out[1] = q.x();
  out[2] = q.y();
  out[3] = q.z();
}
inline Vec3 Vec3From(const double* v) { return Vec3(v[0], v[1], v[2]); }

// ||Log(q)||: the rotation angle of q in [0, pi], robust near identity.
inline double QuatAngle(const Quat& q) {
  const double v = std::sqrt(q.x() * q.x() + q.y() * q.y() + q.z() * q.z());
  return 2.0 * std::atan2(v, std::abs(q.w()));
}

// Rotation angle of a^-1 * b: ||Log(a^-1 b)|| (reward table).
inline double RelativeAngle(const Quat& a, const Quat& b) { return QuatAngle(a.conjugate() * b); }

// Gravity direction (0, 0, -1) expressed in the frame of orientation q.
inline Vec3 ProjectedGravity(const Quat& q) { return q.conjugate() * Vec3(0.0, 0.0, -1.0); }

// 6D rotation representation: the first two columns of R(q), column by
// column: (R00, R10, R20, R01, R11, R21).
inline void Rot6d(const Quat& q, float* out) {
  const Mat3 r = q.toRotationMatrix();
  out[0] = static_cast<float>(r(0, 0));
  out[1] = static_cast<float>(r(1, 0));
  out[2] = static_cast<float>(r(2, 0));
  out[3] = static_cast<float>(r(0, 1));
  out[4] = static_cast<float>(r(1, 1));
  out[5] = static_cast<float>(r(2, 1));
}

// Yaw angle (about world z) of orientation q.
inline double Yaw(const Quat& q) {
  return std::atan2(2.0 * (q.w() * q.z() + q.x() * q.y()),
                    1.0 - 2.0 * (q.y() * q.y() + q.z() * q.z()));
}

// Rotation about world z by yaw.
inline Quat YawQuat(double yaw) { return Quat(std::cos(0.5 * yaw), 0.0, 0.0, std::sin(0.5 * yaw)); }

inline double Clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

}  // namespace heft
