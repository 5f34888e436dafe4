// An independent test oracle for the lowest point of a foot: written apart
// from heft::LowestCollisionZ on purpose, for the capsule and sphere geoms
// the robot feet use, so tests do not check the library against itself.
#pragma once

#include <algorithm>

#include <mujoco/mujoco.h>

namespace heft::testing {

// Lowest world z of `body`'s collision capsules and spheres at d's
// current kinematics (1e9 if it has none).
inline double FootLowestZ(const mjModel* m, const mjData* d, int body) {
  double lowest = 1e9;
  for (int g = 0; g < m->ngeom; ++g) {
    if (m->geom_bodyid[g] != body) continue;
    if (m->geom_contype[g] == 0 && m->geom_conaffinity[g] == 0) continue;
    const double* x = d->geom_xpos + 3 * g;
    const double* r = d->geom_xmat + 9 * g;
    const double radius = m->geom_size[3 * g];
    if (m->geom_type[g] == mjGEOM_CAPSULE) {
      // Segment ends at +-half along the local z axis (third column).
      const double half = m->geom_size[3 * g + 1];
      for (double s : {-1.0, 1.0}) lowest = std::min(lowest, x[2] + s * half * r[8] - radius);
    } else if (m->geom_type[g] == mjGEOM_SPHERE) {
      lowest = std::min(lowest, x[2] - radius);
    }
  }
  return lowest;
}

}  // namespace heft::testing
