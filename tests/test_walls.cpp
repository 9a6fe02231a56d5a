// Walls: the force and torque of a plane and of the inside of a cylinder on a platelet equal the sphere-wall law
// summed by hand over the template spheres, and the wall records minus that force (and the sum of the normal
// loads). Separations and directions are computed here from the geometry, not with the library's helper.
// Run for every backend and mode (tests/backend_params.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>

#include "backend_params.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;

namespace {

struct HandSum {
  Vec3 force{0, 0, 0}, torque{0, 0, 0};  // on the platelet (torque about its centre)
  double normal = 0, energy = 0;         // sum of the law's normal force and energy over the sphere contacts
  long long pairs = 0, edge_pairs = 0;
};

HandSum hand_sum(const PlateletTemplate& t, const LawTable& law, Vec3 x, Quat q, const Wall& w) {
  HandSum h;
  const Mat3 R = rotation_matrix(q);
  for (int i = 0; i < t.count(); ++i) {
    const Vec3 lever = R * t.offset[i];
    const Vec3 c = x + lever;
    double r;
    Vec3 dir;
    if (w.type == WallType::Plane) {
      r = dot(c - w.point, w.normal) - t.radius[i];
      dir = w.normal;
    } else {
      const Vec3 radial{c.x - w.point.x, c.y - w.point.y, 0.0};
      const double rho = norm(radial);
      r = w.radius - rho - t.radius[i];
      dir = (-1.0 / rho) * radial;  // a repulsive wall pushes the sphere towards the axis
    }
    // The library's helper agrees with the geometry.
    Vec3 dir2;
    EXPECT_NEAR(wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, c, t.radius[i], dir2), r, 1e-15);
    EXPECT_LT(norm(dir2 - dir), 1e-15);
    if (r >= law.shape.cutoff) continue;
    const LawCoeffs& k = law.cls[t.kind[i] == kFace ? static_cast<int>(LawClass::FW) : static_cast<int>(LawClass::EW)];
    const double f = law_force(k, law.shape, r);
    h.force += f * dir;
    h.torque += cross(lever, f * dir);
    h.normal += f;
    h.energy += law_energy(k, law.shape, r);
    ++h.pairs;
    h.edge_pairs += t.kind[i] == kEdge;
  }
  return h;
}

// Moves x along the wall's push direction (the normal of a plane, towards the axis for a cylinder) until the
// platelet's closest sphere is `target` um from the wall.
Vec3 place_near_wall(const PlateletTemplate& t, Vec3 x, Quat q, const Wall& w, double target) {
  const Mat3 R = rotation_matrix(q);
  for (int it = 0; it < 3; ++it) {  // exact for planes in one pass, converges for the cylinder
    double m = INFINITY;
    for (int i = 0; i < t.count(); ++i) {
      Vec3 d;
      m = std::min(m, wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, x + R * t.offset[i],
                                      t.radius[i], d));
    }
    Vec3 dir = w.normal;
    if (w.type == WallType::CylinderInside) {
      const Vec3 radial{x.x - w.point.x, x.y - w.point.y, 0.0};
      dir = (-1.0 / norm(radial)) * radial;
    }
    x += (target - m) * dir;
  }
  return x;
}

void expect_backend_matches(const BackendTest& bt, const PlateletTemplate& t, const LawTable& law, Vec3 x, Quat q,
                            const std::vector<Wall>& walls, int threads, const char* what) {
  std::vector<HandSum> h;
  HandSum total;
  for (const auto& w : walls) {
    h.push_back(hand_sum(t, law, x, q, w));
    total.force += h.back().force;
    total.torque += h.back().torque;
    total.energy += h.back().energy;
    total.pairs += h.back().pairs;
  }
  PlateletState s;
  s.add(x, q);
  auto b = bt.make();
  b->initialize(make_setup(t, law, Box{}, walls, threads), s);
  PlateletState o;
  b->download(o);
  const StepReport r = b->report();
  const double fs = norm(total.force), ts = norm(total.torque) + 1e-3 * fs;
  EXPECT_GT(fs, 0.01) << what;
  EXPECT_LE(norm(o.force[0] - total.force), bt.tol(1e-12, fs)) << what;
  EXPECT_LE(norm(o.torque[0] - total.torque), bt.tol(1e-12, ts)) << what;
  EXPECT_EQ(r.wall_pairs, total.pairs) << what;
  EXPECT_NEAR(b->potential_energy(), total.energy, bt.rel(1e-12) * std::fabs(total.energy)) << what;
  ASSERT_EQ(r.wall_force.size(), walls.size());
  ASSERT_EQ(r.wall_normal.size(), walls.size());
  for (size_t w = 0; w < walls.size(); ++w) {
    EXPECT_GT(h[w].pairs, 0) << what << ": wall " << w << " is touched";
    // The wall feels minus the platelet's force from that wall, and the sum of the normal loads.
    EXPECT_LE(norm(r.wall_force[w] + h[w].force), bt.tol(1e-12, fs)) << what << ": wall " << w;
    EXPECT_NEAR(r.wall_normal[w], h[w].normal, bt.tol(1e-12, std::fabs(h[w].normal)) + 1e-15) << what << ": wall " << w;
  }
  // The oracle agrees too (independent of the backend's wall lists).
  const PairProbe p = probe_wall(t, law, x, q, walls);
  EXPECT_LE(norm(p.force_on_b - total.force), 1e-12 * fs) << what;
}

// Rotation taking the body z axis (the platelet normal) to the unit vector n, then turned by `twist` about n.
Quat quat_z_to(Vec3 n, double twist) {
  const Vec3 z{0, 0, 1};
  const Vec3 c = cross(z, n);
  const Quat tw = quat_from_axis_angle(z, twist);
  if (norm(c) < 1e-14) return dot(z, n) > 0 ? tw : normalized(quat_from_axis_angle({1, 0, 0}, M_PI) * tw);
  return normalized(quat_from_axis_angle((1.0 / norm(c)) * c, std::acos(std::clamp(dot(z, n), -1.0, 1.0))) * tw);
}

class Walls : public BackendTest {};

}  // namespace

TEST_P(Walls, TiltedPlaneMatchesHandSum) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  Wall w;
  w.name = "plane";
  const Vec3 n{0.2, -0.1, 1.0};
  w.normal = (1.0 / norm(n)) * n;
  w.point = {0.3, -0.2, 0.1};
  // Face nearly parallel to the plane (FW pairs over much of the face; 3 mrad tilt gives a torque) ...
  const Quat q_face = normalized(quat_from_axis_angle({0.6, 0.8, 0}, 0.003) * quat_z_to(w.normal, 0.4));
  const Vec3 x1 = place_near_wall(t, {0, 0, 1}, q_face, w, 0.0018);
  expect_backend_matches(*this, t, law, x1, q_face, {w}, 2, "plane, face nearly parallel");
  const HandSum h1 = hand_sum(t, law, x1, q_face, w);
  EXPECT_GT(h1.pairs, 300);
  // ... and tilted by 0.25 rad, touching with one edge first (EW and FW pairs, large torque).
  const Quat q_edge = normalized(quat_from_axis_angle({1, 0, 0}, 0.25) * quat_z_to(w.normal, 1.1));
  const Vec3 x2 = place_near_wall(t, {0, 0, 1}, q_edge, w, 0.0012);
  expect_backend_matches(*this, t, law, x2, q_edge, {w}, 1, "plane, edge first");
  const HandSum h2 = hand_sum(t, law, x2, q_edge, w);
  EXPECT_GT(h2.edge_pairs, 0);
  EXPECT_GT(norm(h2.torque), 1e-3 * norm(h2.force));
}

TEST_P(Walls, CylinderMatchesHandSum) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  Wall cyl;
  cyl.name = "cylinder";
  cyl.type = WallType::CylinderInside;
  cyl.point = {0.5, -0.3, 0};
  cyl.radius = 2.0;
  const double phi = 0.7;
  const Vec3 out{std::cos(phi), std::sin(phi), 0};  // outward radial direction at the contact
  const Vec3 start = cyl.point + 1.0 * out + Vec3{0, 0, 3.0};
  // Face-on to the curved wall: the face's middle touches, the rim curves away (radius 2 against a 1 um plate).
  const Quat q_face = quat_z_to(out, 0.3);
  const Vec3 x1 = place_near_wall(t, start, q_face, cyl, 0.0015);
  expect_backend_matches(*this, t, law, x1, q_face, {cyl}, 1, "cylinder, face-on");
  EXPECT_GT(hand_sum(t, law, x1, q_face, cyl).pairs, 5);
  // Edge-on: the platelet's plane contains the radial direction, its edge spheres meet the wall (EW).
  const Vec3 tangent{-std::sin(phi), std::cos(phi), 0};
  const Quat q_edge = normalized(quat_from_axis_angle(out, 0.15) * quat_z_to(tangent, 0.2));
  const Vec3 x2 = place_near_wall(t, start, q_edge, cyl, 0.0012);
  expect_backend_matches(*this, t, law, x2, q_edge, {cyl}, 2, "cylinder, edge-on");
  const HandSum h2 = hand_sum(t, law, x2, q_edge, cyl);
  EXPECT_GT(h2.edge_pairs, 0);
  // At 0.0012 um (< ell) the wall repels: the force points towards the axis, nearly radially.
  EXPECT_LT(dot(h2.force, out), -0.9 * norm(h2.force));
}

// A platelet in the corner between the bottom platen and the cylinder: both walls load it, each wall records its
// own share.
TEST_P(Walls, CornerPlateAndCylinderRecordedSeparately) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  Wall bottom;
  bottom.name = "bottom";
  bottom.point = {0, 0, 0};
  bottom.normal = {0, 0, 1};
  Wall cyl;
  cyl.name = "cylinder";
  cyl.type = WallType::CylinderInside;
  cyl.radius = 1.5;
  const Vec3 out{1, 0, 0};
  const Quat q = normalized(quat_from_axis_angle({0, 0, 1}, 0.05) * quat_z_to(out, 0.37));  // standing, face to the wall
  Vec3 x = place_near_wall(t, {0.9, 0, 0.6}, q, cyl, 0.0016);
  x = place_near_wall(t, x, q, bottom, 0.0021);
  expect_backend_matches(*this, t, law, x, q, {bottom, cyl}, 2, "corner");
}

// A moving platen: advance() moves it by speed * dt along its normal each step, the list follows, and the
// forces still match the hand sum at the new position.
TEST_P(Walls, MovingPlatenForcesFollowIt) {
  // A heavy platelet (mass and inertia x 1e8) stays put while the platen comes down on it.
  PlateletTemplate t = default_template();
  t.mass *= 1e8;
  t.inertia = 1e8 * t.inertia;
  const LawTable law = test_law();
  Wall top;
  top.name = "top";
  top.point = {0, 0, 1.0};
  top.normal = {0, 0, -1};
  top.speed = 0.1;  // um/us, towards the sample
  const Quat q = quat_z_to({0, 0, 1}, 0.2);
  const Vec3 x = place_near_wall(t, {0, 0, 0.5}, q, top, 0.0095);  // just inside the cutoff
  const HandSum h0 = hand_sum(t, law, x, q, top);
  PlateletState s;
  s.add(x, q);
  auto b = make();
  b->initialize(make_setup(t, law, Box{}, {top}, 1), s);
  EXPECT_LE(norm(b->report().wall_force[0] + h0.force), tol(1e-12, norm(h0.force)));
  Dynamics dyn;
  dyn.dt = 0.001;  // 0.0001 um per step: 80 steps take the platen 0.008 um closer, past skin/2
  b->advance(80, dyn);
  const std::vector<Wall> moved = b->walls();
  EXPECT_NEAR(moved[0].point.z, 1.0 - 80 * 0.1 * 0.001, 1e-14);
  PlateletState o;
  b->download(o);
  EXPECT_LT(norm(o.pos[0] - x), 1e-6);
  const HandSum h = hand_sum(t, law, o.pos[0], o.quat[0], moved[0]);
  std::cout << "moving platen: " << h0.pairs << " pairs, " << norm(h0.force) << " nN at the start; " << h.pairs
            << " pairs, " << norm(h.force) << " nN after 80 steps\n";
  EXPECT_GT(h.pairs, 300);
  EXPECT_GT(norm(h.force), 10 * norm(h0.force)) << "the platen now presses on the platelet";
  EXPECT_LE(norm(o.force[0] - h.force), tol(1e-12, norm(h.force)));
  EXPECT_LE(norm(b->report().wall_force[0] + h.force), tol(1e-12, norm(h.force)));
  EXPECT_GE(b->report().rebuilds, 2);
}

CLAYDEM_BACKEND_TESTS(Walls);
