// Geometry queries on a robot's collision geoms (after kinematics).
#pragma once

#include <mujoco/mujoco.h>

#include "heft/common/math.h"

namespace heft {

// Lowest world point of geom g placed at `pos` with row-major rotation `mat`
// (column i = local axis i). Spheres, capsules, cylinders and boxes are
// exact; other types use the bounding sphere.
Vec3 GeomLowestPoint(const mjModel* m, int g, const double* pos, const double* mat);

// Lowest world z over the collision geoms (contype or conaffinity set) of
// `body` at d's current kinematics; the body origin's z when it has none.
double LowestCollisionZ(const mjModel* m, const mjData* d, int body);

}  // namespace heft
