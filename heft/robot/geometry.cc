#include "heft/robot/geometry.h"

#include <cmath>
#include <limits>

namespace heft {

Vec3 GeomLowestPoint(const mjModel* m, int g, const double* pos, const double* r) {
  const Vec3 c = Vec3From(pos);
  const double* size = m->geom_size + 3 * g;
  const Vec3 ax(r[0], r[3], r[6]), ay(r[1], r[4], r[7]), az(r[2], r[5], r[8]);
  auto sign = [](double v) { return v > 0 ? 1.0 : -1.0; };
  switch (m->geom_type[g]) {
    case mjGEOM_SPHERE:
      return c - Vec3(0, 0, size[0]);
    // Capsule: the lower segment end minus the radius.
    case mjGEOM_CAPSULE:
      return c - sign(az.z()) * size[1] * az - Vec3(0, 0, size[0]);
    case mjGEOM_CYLINDER: {
      // The rim point below the lower cap centre.
      Vec3 down = Vec3(0, 0, -1) - az * (-az.z());
      if (down.norm() > 1e-9) down.normalize();
      return c - sign(az.z()) * size[1] * az + size[0] * down;
    }
    case mjGEOM_BOX:
      return c - sign(ax.z()) * size[0] * ax - sign(ay.z()) * size[1] * ay - sign(az.z()) * size[2] * az;
    default:
      return c - Vec3(0, 0, m->geom_rbound[g]);
  }
}

double LowestCollisionZ(const mjModel* m, const mjData* d, int body) {
  double lowest = std::numeric_limits<double>::infinity();
  for (int g = 0; g < m->ngeom; ++g) {
    if (m->geom_bodyid[g] != body || (m->geom_contype[g] == 0 && m->geom_conaffinity[g] == 0)) continue;
    lowest = std::min(lowest, GeomLowestPoint(m, g, d->geom_xpos + 3 * g, d->geom_xmat + 9 * g).z());
  }
  return std::isfinite(lowest) ? lowest : d->xpos[3 * body + 2];
}

}  // namespace heft
