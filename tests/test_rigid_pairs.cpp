// The CPU backend's rigid platelet-pair lists (template index pairs per platelet pair, evaluated from the
// relative pose; kernels/cpu/neighbours.cpp) and its guard counters (StepReport clamped_pairs, nonfinite,
// max_contact_sum), against the brute-force oracle reference_forces() and brute-force sums written here.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>
#include <limits>
#include <random>

#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;

namespace {

// Per platelet, brute force over all sphere pairs (minimum image of the centres, each platelet's own template
// variant) and all wall contacts: the sum of |pair force|, and the number of evaluations below r_min.
struct BruteSums {
  std::vector<double> contact_sum;
  long long clamped = 0;
};
BruteSums brute_sums(const PlateletTemplate& t, const LawTable& law, const PlateletState& s, const Box& box,
                     const std::vector<Wall>& walls) {
  const int nP = s.count(), nt = t.count();
  BruteSums out;
  out.contact_sum.assign(nP, 0.0);
  std::vector<std::vector<Vec3>> lever(nP, std::vector<Vec3>(nt));
  for (int p = 0; p < nP; ++p) {
    const Mat3 R = rotation_matrix(s.quat[p]);
    const Vec3* off = t.offsets_of_platelet(s.id[p]);
    for (int i = 0; i < nt; ++i) lever[p][i] = R * off[i];
  }
  const double cut = law.shape.cutoff;
  for (int p = 0; p < nP; ++p)
    for (int q = p + 1; q < nP; ++q) {
      const Vec3 dc = min_img(s.pos[p] - s.pos[q], box);
      if (norm(dc) > 2 * t.bounding_radius + cut) continue;
      for (int i = 0; i < nt; ++i)
        for (int j = 0; j < nt; ++j) {
          const double r = norm(dc + lever[p][i] - lever[q][j]) - t.radius[i] - t.radius[j];
          if (r >= cut) continue;
          const double f = std::fabs(law_force(law.cls[pair_class(t.kind[i], t.kind[j])], law.shape, r));
          out.contact_sum[p] += f;
          out.contact_sum[q] += f;
          out.clamped += r < law.shape.r_min;
        }
    }
  for (const Wall& w : walls)
    for (int p = 0; p < nP; ++p)
      for (int i = 0; i < nt; ++i) {
        Vec3 dir;
        const double r = wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, s.pos[p] + lever[p][i],
                                         t.radius[i], dir);
        if (r >= cut) continue;
        out.contact_sum[p] += std::fabs(law_force(law.cls[wall_class(t.kind[i])], law.shape, r));
        out.clamped += r < law.shape.r_min;
      }
  return out;
}

std::unique_ptr<Backend> cpu_backend(const PlateletState& s, const Box& box, const std::vector<Wall>& walls,
                                     int threads, double skin = 0.005) {
  auto b = make_cpu_backend();
  b->initialize(make_setup(default_template(), test_law(), box, walls, threads, skin), s);
  return b;
}

constexpr double kSpeed = 2.5;  // um/us: 5e-5 um per step of 2e-5 us

// Random velocities: translation `v` um/us and a rotation moving the rim by `v` um/us, random directions.
void give_random_velocities(PlateletState& s, double v, unsigned seed) {
  const PlateletTemplate& t = default_template();
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int p = 0; p < s.count(); ++p) {
    Vec3 u{g(rng), g(rng), g(rng)}, w{g(rng), g(rng), g(rng)};
    s.vel[p] = (v / norm(u)) * u;
    const Vec3 omega = (v / (t.bounding_radius * norm(w))) * w;
    const Vec3 wb = transpose_mul(rotation_matrix(s.quat[p]), omega);
    s.angmom[p] = {t.inertia.x * wb.x, t.inertia.y * wb.y, t.inertia.z * wb.z};
  }
}

// Forces, torques, energy and the pair count of a backend's current state against the oracle, each platelet to
// `rel` of its own load (the sum of its pair force magnitudes, and the torque scale of load_scale()).
void expect_oracle(Backend& b, const Box& box, const std::vector<Wall>& walls, double rel, const char* what) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  PlateletState s;
  b.download(s);
  const ReferenceForces ref = reference_forces(t, law, s, box, walls);
  const BruteSums sums = brute_sums(t, law, s, box, walls);
  const LoadScale scale = load_scale(t, law, s, box, walls);
  ASSERT_GT(ref.pairs, 1000) << what;
  double worst = 0;
  for (int p = 0; p < s.count(); ++p) {
    const double fs = std::max(sums.contact_sum[p], scale.force[p]);
    EXPECT_LE(norm(s.force[p] - ref.force[p]), rel * fs + 1e-300) << what << ", platelet " << p;
    EXPECT_LE(norm(s.torque[p] - ref.torque[p]), rel * scale.torque[p] + 1e-14 * fs) << what << ", platelet " << p;
    if (fs > 0) worst = std::max(worst, norm(s.force[p] - ref.force[p]) / fs);
  }
  const StepReport r = b.report();
  EXPECT_EQ(r.interacting_pairs, ref.pairs) << what;
  EXPECT_NEAR(b.potential_energy(), ref.energy, rel * std::fabs(ref.energy) + 1e-15) << what;
  std::cout << "  " << what << ": " << ref.pairs << " sphere pairs, " << r.list_pairs << " list entries, "
            << r.rebuilds << " rebuilds; worst force error relative to the platelet's load " << worst << "\n";
}

// Forces of a backend that has stepped (its lists built some steps ago) against a backend built afresh on the
// same state: the rebuild timing must not change the forces beyond round-off. An entry's separation is the same
// expression in both, but where it falls in the vectorised loop (vector body or scalar tail, FMA or not) depends
// on the list it is in; pairs near the clamp amplify that last-bit difference (see test_neighbours.cpp), hence
// 1e-11 of the platelet's load, as for the oracle on moved states.
void expect_fresh_build_agrees(Backend& stepped, const Box& box, const std::vector<Wall>& walls, const char* what) {
  PlateletState s;
  stepped.download(s);
  auto fresh = cpu_backend(s, box, walls, 2);
  PlateletState f;
  fresh->download(f);
  const BruteSums sums = brute_sums(default_template(), test_law(), s, box, walls);
  for (int p = 0; p < s.count(); ++p) {
    EXPECT_LE(norm(s.force[p] - f.force[p]), 1e-11 * sums.contact_sum[p] + 1e-300) << what << ", platelet " << p;
    EXPECT_LE(norm(s.torque[p] - f.torque[p]), 1e-11 * sums.contact_sum[p] * default_template().bounding_radius + 1e-300)
        << what << ", platelet " << p;
  }
  EXPECT_EQ(stepped.report().interacting_pairs, fresh->report().interacting_pairs) << what;
}

// Stacks of near-parallel platelets (gaps 0.0015-0.006 um) in free space, as in the dense benchmark, and a
// periodic box whose columns 0 and 2 touch only across the x and y boundaries, with platelets below box.lo.z
// and two moved by whole periods.
PlateletState stacks_free_space() {
  DenseOptions o;
  o.columns_x = 2;
  o.columns_y = 1;
  o.stack_height = 6;
  o.free_platelets = 3;
  o.seed = 4242;
  return dense_configuration(default_template(), o);
}
struct Periodic {
  Box box;
  PlateletState state;
};
Periodic stacks_periodic() {
  Periodic pc;
  DenseOptions o;
  o.columns_x = 3;
  o.columns_y = 3;
  o.stack_height = 2;
  o.free_platelets = 3;
  o.seed = 5151;
  o.origin = {0.2, 0.3, -0.33};
  pc.box.lo = {0, 0, -0.3};
  pc.box.hi = {3 * o.pitch, 3 * o.pitch, 1.9};
  for (auto& p : pc.box.periodic) p = true;
  o.box = pc.box;
  pc.state = dense_configuration(default_template(), o);
  const Vec3 L = pc.box.length();
  pc.state.pos[3] += Vec3{-L.x, L.y, 0};
  pc.state.pos[pc.state.count() - 1] += Vec3{0, 0, L.z};
  return pc;
}

// Runs `steps` steps of random motion (rim and centre speeds `v`), then checks the state against the oracle and
// against a fresh build.
void run_and_check(PlateletState s, const Box& box, int steps, double v, const char* what) {
  give_random_velocities(s, v, 9);
  auto b = cpu_backend(s, box, {}, 2);
  expect_oracle(*b, box, {}, 1e-12, what);
  Dynamics dyn;
  dyn.dt = 2e-5;
  const long long rb0 = b->report().rebuilds;
  b->advance(steps, dyn);
  const StepReport r = b->report();
  EXPECT_GT(r.rebuilds, rb0) << what << ": the lists were rebuilt on the way";
  EXPECT_FALSE(r.nonfinite) << what;
  expect_oracle(*b, box, {}, 1e-11, what);
  expect_fresh_build_agrees(*b, box, {}, what);
}

}  // namespace

TEST(RigidPairs, DenseStacksMatchOracleWhileMoving) {
  // 5e-5 um per step, centre and rim: after 60 steps every centre has moved more than skin/2 (a rebuild).
  run_and_check(stacks_free_space(), Box{}, 60, kSpeed, "stacks, free space");
}

TEST(RigidPairs, PeriodicAcrossBoundaryMatchesOracleWhileMoving) {
  const Periodic pc = stacks_periodic();
  // Interacting platelet pairs whose raw centre difference exceeds half a period on some axis.
  int across = 0;
  const Vec3 L = pc.box.length();
  const PlateletTemplate& t = default_template();
  for (int p = 0; p < pc.state.count(); ++p)
    for (int q = p + 1; q < pc.state.count(); ++q) {
      const Vec3 d = pc.state.pos[q] - pc.state.pos[p];
      const bool wraps = std::fabs(d.x) > 0.5 * L.x || std::fabs(d.y) > 0.5 * L.y || std::fabs(d.z) > 0.5 * L.z;
      if (wraps && min_surface_separation(t, pc.state.pos[p], pc.state.quat[p], pc.state.pos[q], pc.state.quat[q],
                                          pc.box) < test_law().shape.cutoff)
        ++across;
    }
  EXPECT_GE(across, 4) << "platelet pairs interacting across the periodic boundary";
  run_and_check(pc.state, pc.box, 60, kSpeed, "stacks, periodic");
}

TEST(RigidPairs, OneAndTwoThreadsAgreeAndRepeatBitwise) {
  PlateletState s = stacks_free_space();
  give_random_velocities(s, kSpeed, 3);
  Dynamics dyn;
  dyn.dt = 2e-5;
  PlateletState out[3];
  const int threads[3] = {1, 2, 2};
  for (int k = 0; k < 3; ++k) {
    auto b = cpu_backend(s, Box{}, {}, threads[k]);
    b->advance(30, dyn);
    b->download(out[k]);
  }
  const BruteSums sums = brute_sums(default_template(), test_law(), out[0], Box{}, {});
  for (int p = 0; p < s.count(); ++p) {
    EXPECT_EQ(out[1].pos[p].x, out[2].pos[p].x);
    EXPECT_EQ(out[1].quat[p].w, out[2].quat[p].w);
    EXPECT_EQ(out[1].force[p].x, out[2].force[p].x);
    EXPECT_EQ(out[1].torque[p].z, out[2].torque[p].z);
    EXPECT_LE(norm(out[0].force[p] - out[1].force[p]), 1e-10 * sums.contact_sum[p] + 1e-300) << "platelet " << p;
  }
}

// Two stacked platelets turning together about their common centre: every rim sphere moves several skins, the
// relative pose stays (almost) the same, so the list is kept, and the forces stay exact.
TEST(RigidPairs, CollectiveRotationNeedsNoRebuild) {
  const PlateletTemplate& t = default_template();
  PlateletState s;
  const Quat q0 = quat_from_axis_angle({0, 0, 1}, 0.3), q1 = quat_from_axis_angle({0, 0, 1}, 1.1);
  s.add({0, 0, 0}, q0);
  s.add(place_at_separation(t, {0, 0, 0}, q0, q1, {0.01, 0.02, 1.0}, 0.0025), q1);
  const Vec3 c = 0.5 * (s.pos[0] + s.pos[1]);
  const Vec3 omega{-2.0, 4.0, 9.0};  // rad/us, nearly normal to the rim vector below
  const double dt = 2e-5;
  const int steps = 80;               // rim moves ~|omega| 0.45 um steps dt = 0.0072 um > skin
  for (int p = 0; p < 2; ++p) {
    s.vel[p] = cross(omega, s.pos[p] - c);
    const Vec3 wb = transpose_mul(rotation_matrix(s.quat[p]), omega);
    s.angmom[p] = {t.inertia.x * wb.x, t.inertia.y * wb.y, t.inertia.z * wb.z};
  }
  EXPECT_GT(norm(omega) * t.bounding_radius * steps * dt, 0.005);
  auto b = cpu_backend(s, Box{}, {}, 1);
  const long long rb0 = b->report().rebuilds;
  Dynamics dyn;
  dyn.dt = dt;
  b->advance(steps, dyn);
  PlateletState o;
  b->download(o);
  // The rim did move more than a skin in the world frame.
  const Vec3 rim{0.45, 0.0, 0.0};
  EXPECT_GT(norm(rotate(o.quat[0], rim) - rotate(s.quat[0], rim)), 0.005);
  EXPECT_EQ(b->report().rebuilds, rb0) << "a collective rotation needs no rebuild";
  const ReferenceForces ref = reference_forces(t, test_law(), o, Box{}, {});
  ASSERT_GT(ref.pairs, 100);
  EXPECT_EQ(b->report().interacting_pairs, ref.pairs);
  const BruteSums bs = brute_sums(t, test_law(), o, Box{}, {});
  for (int p = 0; p < 2; ++p) EXPECT_LE(norm(o.force[p] - ref.force[p]), 1e-12 * bs.contact_sum[p]);
}

// Two platelets pushed so far together that some sphere pairs are below the clamp r_min, and a platelet pushed
// into a wall: clamped_pairs counts those evaluations, per step, as the brute-force count does.
TEST(Guards, ClampedPairsCountedPerStep) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const Quat q0{1, 0, 0, 0}, q1 = quat_from_axis_angle({0, 0, 1}, 0.2);
  PlateletState s;
  s.add({0, 0, 0}, q0);
  s.add(place_at_separation(t, {0, 0, 0}, q0, q1, {0.0, 0.03, 1.0}, 0.25 * law.shape.r_min), q1);
  {
    auto b = cpu_backend(s, Box{}, {}, 2);
    const BruteSums bs = brute_sums(t, law, s, Box{}, {});
    ASSERT_GT(bs.clamped, 0);
    b->compute_forces();
    EXPECT_EQ(b->report().clamped_pairs, bs.clamped);
    Dynamics dyn;
    dyn.dt = 1e-13;  // the poses move by ~1e-17 um: the same pairs every step
    b->advance(3, dyn);
    EXPECT_EQ(b->report().clamped_pairs, 3 * bs.clamped) << "summed over the steps of the last advance()";
    EXPECT_FALSE(b->report().nonfinite);
  }
  {
    // Apart: no clamped pair.
    PlateletState apart = s;
    apart.pos[1] += Vec3{0, 0, 0.004};
    auto b = cpu_backend(apart, Box{}, {}, 2);
    ASSERT_EQ(brute_sums(t, law, apart, Box{}, {}).clamped, 0);
    b->compute_forces();
    EXPECT_EQ(b->report().clamped_pairs, 0);
    EXPECT_GT(b->report().interacting_pairs, 0);
  }
  {
    // A tilted platelet whose lowest sphere is r_min/4 above a plane.
    PlateletState one;
    const Quat tilt = quat_from_axis_angle({1, 0, 0}, 0.05);
    one.add({0, 0, 0}, tilt);
    double zmin = INFINITY;
    const Mat3 R = rotation_matrix(tilt);
    for (int i = 0; i < t.count(); ++i) zmin = std::min(zmin, (R * t.offset[i]).z - t.radius[i]);
    Wall floor;
    floor.name = "floor";
    floor.point = {0, 0, zmin - 0.25 * law.shape.r_min};
    const std::vector<Wall> walls{floor};
    const BruteSums bs = brute_sums(t, law, one, Box{}, walls);
    ASSERT_GT(bs.clamped, 0);
    auto b = cpu_backend(one, Box{}, walls, 1);
    b->compute_forces();
    EXPECT_EQ(b->report().clamped_pairs, bs.clamped);
  }
}

TEST(Guards, NonFiniteReported) {
  const PlateletTemplate& t = default_template();
  PlateletState s = stacks_free_space();
  Dynamics dyn;
  dyn.dt = 2e-5;
  {
    auto b = cpu_backend(s, Box{}, {}, 2);
    b->advance(2, dyn);
    EXPECT_FALSE(b->report().nonfinite) << "a clean run";
  }
  {
    PlateletState bad = s;
    bad.pos[2].y = std::numeric_limits<double>::quiet_NaN();
    auto b = cpu_backend(bad, Box{}, {}, 2);
    b->compute_forces();
    EXPECT_TRUE(b->report().nonfinite) << "a NaN position";
  }
  {
    PlateletState bad = s;
    bad.quat[1].x = std::numeric_limits<double>::infinity();
    auto b = cpu_backend(bad, Box{}, {}, 1);
    b->compute_forces();
    EXPECT_TRUE(b->report().nonfinite) << "an infinite quaternion";
  }
  {
    PlateletState bad = s;
    bad.vel[0].z = std::numeric_limits<double>::quiet_NaN();
    auto b = cpu_backend(bad, Box{}, {}, 2);
    b->compute_forces();
    EXPECT_FALSE(b->report().nonfinite) << "forces of a finite pose are finite";
    b->advance(1, dyn);
    EXPECT_TRUE(b->report().nonfinite) << "a NaN velocity carried into the position";
    // A clean state uploaded again: the next advance() starts the guards afresh.
    b->upload(s);
    b->advance(1, dyn);
    EXPECT_FALSE(b->report().nonfinite);
  }
  (void)t;
}

TEST(Guards, MaxContactSumIsTheLargestPlateletLoad) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const PlateletState s = stacks_free_space();
  auto b = cpu_backend(s, Box{}, {}, 2);
  b->compute_forces();
  const BruteSums bs = brute_sums(t, law, s, Box{}, {});
  const double want = *std::max_element(bs.contact_sum.begin(), bs.contact_sum.end());
  ASSERT_GT(want, 1.0);
  EXPECT_NEAR(b->report().max_contact_sum, want, 1e-12 * want);
  EXPECT_FALSE(b->report().sum_out_of_range) << "the CPU accumulates in double: no fixed-point range";
}

// A platelet falling onto a floor from 0.05 um: the wall list is rebuilt in time (the sphere-wall pair count
// and the forces follow the oracle at every check), and because the platelet's threshold for that wall starts
// at its distance, not at the skin, it needs far fewer rebuilds than one per skin/2 of fall.
TEST(RigidPairs, FallOntoAWallIsSeenInTime) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const Quat tilt = quat_from_axis_angle({0.6, 0.8, 0.0}, 0.03);
  PlateletState s;
  s.add({0, 0, 0}, tilt);
  double zmin = INFINITY;
  const Mat3 R = rotation_matrix(tilt);
  for (int i = 0; i < t.count(); ++i) zmin = std::min(zmin, (R * t.offset[i]).z - t.radius[i]);
  Wall floor;
  floor.name = "floor";
  floor.point = {0, 0, zmin - 0.05};
  const std::vector<Wall> walls{floor};
  const double dt = 2e-5, v = 2.0;  // 4e-5 um per step: the gap closes in ~1250 steps
  s.vel[0] = {0, 0, -v};
  auto b = cpu_backend(s, Box{}, walls, 1);
  Dynamics dyn;
  dyn.dt = dt;
  long long seen = 0;
  for (int check = 0; check < 14; ++check) {
    b->advance(100, dyn);
    PlateletState o;
    b->download(o);
    const ReferenceForces ref = reference_forces(t, law, o, Box{}, walls);
    const long long oracle_pairs = ref.class_pairs[3] + ref.class_pairs[4];
    EXPECT_EQ(b->report().wall_pairs, oracle_pairs) << "after " << 100 * (check + 1) << " steps";
    const BruteSums bs = brute_sums(t, law, o, Box{}, walls);
    EXPECT_LE(norm(o.force[0] - ref.force[0]), 1e-12 * bs.contact_sum[0] + 1e-300);
    seen = std::max(seen, oracle_pairs);
  }
  EXPECT_GT(seen, 0) << "the platelet reached the floor";
  // One rebuild per skin/2 of fall would be 20 before contact alone.
  EXPECT_LT(b->report().rebuilds, 12) << "rebuilds follow the distance to the wall";
  std::cout << "  fall onto a wall: " << seen << " sphere-wall pairs at most, " << b->report().rebuilds << " rebuilds\n";
}

// Platelet b starts `gap` um from platelet a along `dir` (closest sphere pair) and closes in at `per_step` um
// per step; every `every` steps the interacting-pair count must equal the oracle's and the forces agree with it.
// Returns the number of checks at which the two were in contact.
// (place_at_separation() finds gaps up to 0.05 um; `extra` um along dir are added to that.)
int approach_and_check(Vec3 dir, Quat qb, double gap, double per_step, int checks, int every, const char* what,
                       double extra = 0) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const Quat qa = quat_from_axis_angle({0, 0, 1}, 0.1);
  PlateletState s;
  s.add({0, 0, 0}, qa);
  s.add(place_at_separation(t, {0, 0, 0}, qa, qb, dir, gap) + (extra / norm(dir)) * dir, qb);
  const double dt = 2e-5;
  s.vel[1] = (-per_step / dt / norm(dir)) * dir;
  auto b = cpu_backend(s, Box{}, {}, 1);
  Dynamics dyn;
  dyn.dt = dt;
  int touching = 0;
  for (int check = 0; check < checks; ++check) {
    b->advance(every, dyn);
    PlateletState o;
    b->download(o);
    const ReferenceForces ref = reference_forces(t, law, o, Box{}, {});
    EXPECT_EQ(b->report().interacting_pairs, ref.pairs) << what << ", after " << every * (check + 1) << " steps";
    const BruteSums bs = brute_sums(t, law, o, Box{}, {});
    for (int p = 0; p < 2; ++p) EXPECT_LE(norm(o.force[p] - ref.force[p]), 1e-11 * bs.contact_sum[p] + 1e-300) << what;
    touching += ref.pairs > 0;
  }
  std::cout << "  " << what << ": " << touching << " of " << checks << " checks in contact, " << b->report().rebuilds
            << " rebuilds\n";
  return touching;
}

// Two parallel, twisted platelets closing in face to face from a gap of 0.02 um (beyond cutoff + skin) at
// 2e-4 um per step, checked every 5 steps (a quarter of a skin): the template pairs entering the cutoff must be
// in the list. A rebuild threshold larger than the skin lets pairs enter the cutoff unlisted and fails this.
TEST(RigidPairs, ApproachSeenInTime) {
  const int touching = approach_and_check({0.02, -0.01, 1.0}, quat_from_axis_angle({0, 0, 1}, 0.47), 0.02, 2e-4, 18,
                                          5, "face to face");
  EXPECT_GE(touching, 6) << "the platelets came into contact during the checks";
}

// Two coplanar platelets closing in corner to corner, starting with their bounding spheres 0.005 um beyond the
// broad phase's reach (cutoff + skin + margin = 0.065 um apart): the platelet pair is not in the list at first
// and must enter it before the corner spheres interact, which they do within ~0.07 um of travel (a corner
// sphere defines the bounding radius). A new-pair criterion four times too loose (a rebuild only after a
// centre has moved 0.11 um) fails this.
TEST(RigidPairs, NewPlateletPairSeenInTime) {
  const PlateletTemplate& t = default_template();
  int corner = 0;
  for (int i = 0; i < t.count(); ++i)
    if (norm(t.offset[i]) + t.radius[i] > norm(t.offset[corner]) + t.radius[corner]) corner = i;
  const Quat q = quat_from_axis_angle({0, 0, 1}, 0.1);
  const Vec3 dir = rotate(q, Vec3{t.offset[corner].x, t.offset[corner].y, 0.0});
  const double d0 = norm(place_at_separation(t, {0, 0, 0}, q, q, dir, 0.04));
  const double extra = 2 * t.bounding_radius + 0.065 + 0.005 - d0;
  ASSERT_GT(extra, 0.0);
  const int touching = approach_and_check(dir, q, 0.04, 5e-4, 30, 10, "corner to corner", extra);
  EXPECT_GE(touching, 2) << "the corners came into contact during the checks";
}
