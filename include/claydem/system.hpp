// Plain data describing a scene as the backends see it: platelet states, walls, periodic box.
#pragma once
#include <string>
#include <vector>

#include "claydem/force_law.hpp"
#include "claydem/rigid_body.hpp"
#include "claydem/vec.hpp"

namespace claydem {

// Host copy of all platelet states. Forces and torques are world-frame; angular momentum is body-frame.
struct PlateletState {
  std::vector<int> id;  // stable identity, unchanged by any re-sorting
  std::vector<Vec3> pos, vel, angmom, force, torque;
  std::vector<Quat> quat;

  int count() const { return static_cast<int>(pos.size()); }
  void resize(int n) {
    id.resize(n); pos.resize(n); vel.resize(n); angmom.resize(n); force.resize(n); torque.resize(n);
    quat.resize(n, Quat{1, 0, 0, 0});
  }
  void add(Vec3 x, Quat q) {
    id.push_back(count()); pos.push_back(x); quat.push_back(q);
    vel.push_back({0, 0, 0}); angmom.push_back({0, 0, 0}); force.push_back({0, 0, 0});
    torque.push_back({0, 0, 0});
  }
};

enum class WallType : int { Plane = 0, CylinderInside = 1 };

// A flat rigid boundary. Planes: `point` on the plane, unit `normal` pointing into the sample; a plane
// moves along its normal at `speed` (um/us; the servo sets it). Cylinder: axis along z through point.x,
// point.y, spheres kept inside `radius`.
struct Wall {
  std::string name;
  WallType type = WallType::Plane;
  Vec3 point{0, 0, 0};
  Vec3 normal{0, 0, 1};
  double radius = 0;
  double speed = 0;
};

// Whether two wall lists place the same surfaces (speeds aside): forces depend on where walls are, not on how
// fast they move, so a servo that only sets a platen's speed leaves the evaluated forces valid.
inline bool same_wall_geometry(const std::vector<Wall>& a, const std::vector<Wall>& b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    const Wall &x = a[i], &y = b[i];
    if (x.type != y.type || x.radius != y.radius || x.point.x != y.point.x || x.point.y != y.point.y ||
        x.point.z != y.point.z || x.normal.x != y.normal.x || x.normal.y != y.normal.y || x.normal.z != y.normal.z)
      return false;
  }
  return true;
}

// Separation of a sphere from a wall and the unit vector along which a repulsive force pushes it.
CLAYDEM_HD double wall_separation(int type, Vec3 point, Vec3 normal, double wall_radius, Vec3 x,
                                  double sphere_radius, Vec3& push_dir) {
  if (type == 0) {
    push_dir = normal;
    return dot(x - point, normal) - sphere_radius;
  }
  const double dx = x.x - point.x, dy = x.y - point.y;
  const double rho = sqrt(dx * dx + dy * dy);
  push_dir = rho > 0 ? Vec3{-dx / rho, -dy / rho, 0.0} : Vec3{1, 0, 0};
  return wall_radius - rho - sphere_radius;
}

// One template sphere's part of a wall's tangent stiffness, written once for the servo's host sum
// (wall_tangent_stiffness, host/stages/servo.cpp) and the CUDA kernel (k_wall_stiffness): false when the sphere (at
// world position x) is beyond the law's cutoff from the wall; else true, with `k` the stiffness -dF/dr of its
// sphere-wall class `c` (LawTable::wall_coeffs) at its separation, its stiffening part only (negative counts 0).
CLAYDEM_HD bool sphere_wall_stiffness(const LawCoeffs& c, const LawShape& shape, int type, Vec3 point, Vec3 normal,
                                      double wall_radius, Vec3 x, double sphere_radius, double& k) {
  Vec3 dir;
  const double r = wall_separation(type, point, normal, wall_radius, x, sphere_radius, dir);
  if (r >= shape.cutoff) return false;
  k = fmax(0.0, law_stiffness(c, shape, r));
  return true;
}

// Axis-aligned box; along a periodic axis positions wrap and pairs use the minimum image.
struct Box {
  bool periodic[3] = {false, false, false};
  Vec3 lo{0, 0, 0}, hi{0, 0, 0};
  bool any_periodic() const { return periodic[0] || periodic[1] || periodic[2]; }
  Vec3 length() const { return hi - lo; }
};

CLAYDEM_HD double min_image(double d, bool periodic, double len) {
  return periodic ? d - len * nearbyint(d / len) : d;
}

struct Dynamics {
  double dt = 0;              // us
  Vec3 gravity{0, 0, 0};      // um/us^2, with any gravity factor already applied
  DampingParams damping;
};

struct NeighbourParams {
  double skin = 0.005;  // um, Verlet skin: lists rebuilt when a sphere may have moved skin/2
};

// Two-level Verlet list (both backends): the list built with the skin is pruned to cutoff + this fraction of
// the skin, and re-pruned once some sphere may have moved half of that; the force loops read the pruned list.
constexpr double kInnerSkinFraction = 0.2;

}  // namespace claydem
