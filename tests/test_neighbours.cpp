// The CPU backend's neighbour search (Morton-sorted cells, Verlet list with skin, broad phase, periodic minimum
// image, wall lists) against the brute-force all-pairs oracle reference_forces(), on dense configurations. The
// oracle comparisons run for every backend and mode (tests/backend_params.hpp); thread-count tests are CPU only.
#include <gtest/gtest.h>

#include <cmath>
#include <iostream>

#include "backend_params.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;

namespace {

constexpr double kBuiltRel = 1e-12;  // relative to the platelet's load, as built

// 2 x 2 columns of 4 platelets plus 6 free ones: 22 platelets in free space.
const PlateletState& free_space_config() {
  static const PlateletState s = [] {
    DenseOptions o;
    o.seed = 101;
    return dense_configuration(default_template(), o);
  }();
  return s;
}

// 3 x 3 columns of 3 platelets plus 6 free ones in a box periodic on all three axes. Columns 0 and 2 are
// neighbours only across the x and y boundaries; the lowest platelets of every column lie below box.lo.z (their
// images are at the top), and two platelets are moved by a whole period so coordinates are not wrapped.
struct PeriodicScene {
  Box box;
  PlateletState state;
};
const PeriodicScene& periodic_config() {
  static const PeriodicScene c = [] {
    PeriodicScene pc;
    DenseOptions o;
    o.columns_x = o.columns_y = 3;
    o.stack_height = 3;
    o.free_platelets = 6;
    o.seed = 202;
    o.origin = {0.3, 0.25, -0.38};
    pc.box.lo = {0, 0, -0.3};
    pc.box.hi = {3 * o.pitch, 3 * o.pitch, 1.9};
    for (auto& p : pc.box.periodic) p = true;
    o.box = pc.box;
    pc.state = dense_configuration(default_template(), o);
    const Vec3 L = pc.box.length();
    pc.state.pos[4] += Vec3{L.x, 0, 0};
    pc.state.pos[8] -= Vec3{0, L.y, 0};
    pc.state.pos[pc.state.count() - 1] += Vec3{0, L.y, L.z};
    return pc;
  }();
  return c;
}

// Walls around the free-space configuration: a bottom platen 0.002 um below the lowest sphere, a slightly
// tilted top platen 0.0025 um above the highest, and a cylinder 0.003 um outside the outermost sphere.
std::vector<Wall> walls_around(const PlateletTemplate& t, const PlateletState& s) {
  Vec3 axis{0, 0, 0};
  for (const auto& p : s.pos) axis += p;
  axis = (1.0 / s.count()) * axis;
  axis.z = 0;
  const Vec3 ntop = [] {
    const Vec3 v{0.05, -0.03, -1.0};
    return (1.0 / norm(v)) * v;
  }();
  double zmin = INFINITY, mtop = INFINITY, rho_max = 0;
  for (int p = 0; p < s.count(); ++p) {
    const Mat3 R = rotation_matrix(s.quat[p]);
    for (int i = 0; i < t.count(); ++i) {
      const Vec3 x = s.pos[p] + R * t.offset[i];
      zmin = std::min(zmin, x.z - t.radius[i]);
      mtop = std::min(mtop, dot(x, ntop) - t.radius[i]);
      rho_max = std::max(rho_max, std::hypot(x.x - axis.x, x.y - axis.y) + t.radius[i]);
    }
  }
  Wall bottom;
  bottom.name = "bottom";
  bottom.point = {0, 0, zmin - 0.002};
  bottom.normal = {0, 0, 1};
  Wall top;
  top.name = "top";
  top.point = (mtop - 0.0025) * ntop;
  top.normal = ntop;
  Wall cyl;
  cyl.name = "cylinder";
  cyl.type = WallType::CylinderInside;
  cyl.point = axis;
  cyl.radius = rho_max + 0.003;
  return {bottom, top, cyl};
}

// Downloads the backend's state and compares its forces, torques, energy, pair counts and wall forces with the
// oracle evaluated on that same state. The tolerance for each platelet is 1e-12 of its own load (the sum of the
// magnitudes of its pair forces, or of their torques), the scale of the round-off of sums taken in different
// orders; a net force that nearly cancels is still checked to 1e-12 of the forces that make it up.
// `moved`: the state comes from the random moves of the rebuild tests. There some pairs separate (so not every
// platelet or wall need be loaded) and some close to the clamp r_min = 0.0002 um. The law's relative sensitivity
// to a round-off in the separation is alpha eps |x| / r: ~1e-13 at the 0.0006 um closest pair of the built
// configurations, ~2e-12 at r_min, where the backend (world sphere positions) and the oracle (centre difference plus
// lever arms) may differ by that much. So moved states are checked to 1e-11 of the platelet's load.
ReferenceForces expect_matches_reference(const BackendTest& bt, Backend& b, const PlateletTemplate& t,
                                         const LawTable& law, const Box& box, const std::vector<Wall>& walls,
                                         bool moved = false) {
  const bool all_touch = !moved;
  const double kRel = bt.rel(moved ? 1e-11 : kBuiltRel);
  const double kAbs = bt.tol(0.0, 0.0);  // the fixed-point rounding of a GPU mode (0 on the CPU)
  PlateletState s;
  b.download(s);
  const ReferenceForces ref = reference_forces(t, law, s, box, walls);
  const LoadScale scale = load_scale(t, law, s, box, walls);
  const double fscale = max_norm(ref.force);
  EXPECT_GT(fscale, 1.0);  // nN: the configuration is loaded, not empty
  int loaded = 0;
  double ferr = 0, terr = 0;
  for (int p = 0; p < s.count(); ++p) {
    EXPECT_LE(norm(s.force[p] - ref.force[p]), kRel * scale.force[p] + kAbs) << "platelet " << p;
    EXPECT_LE(norm(s.torque[p] - ref.torque[p]), kRel * scale.torque[p] + kAbs) << "platelet " << p;
    if (scale.force[p] > 0) {
      ferr = std::max(ferr, norm(s.force[p] - ref.force[p]) / scale.force[p]);
      terr = std::max(terr, norm(s.torque[p] - ref.torque[p]) / scale.torque[p]);
    }
    loaded += scale.force[p] > 0;
  }
  std::cout << "  " << s.count() << " platelets, " << ref.pairs << " sphere pairs (FF " << ref.class_pairs[0]
            << ", EF " << ref.class_pairs[1] << ", EE " << ref.class_pairs[2] << ", wall "
            << ref.class_pairs[3] + ref.class_pairs[4] << "), max |F| " << fscale
            << " nN; worst error relative to the platelet's load: force " << ferr << ", torque " << terr << "\n";
  if (all_touch) EXPECT_EQ(loaded, s.count()) << "every platelet of a dense configuration interacts";
  else EXPECT_GE(loaded, s.count() / 2);
  const double e = b.potential_energy();
  EXPECT_NEAR(e, ref.energy, kRel * std::fabs(ref.energy) + 1e-15);
  const StepReport r = b.report();
  if (!bt.param().mixed) {  // a float distance may put a pair at the cutoff on the other side
    EXPECT_EQ(r.interacting_pairs, ref.pairs);
    EXPECT_EQ(r.wall_pairs, ref.class_pairs[3] + ref.class_pairs[4]);
  }
  EXPECT_GE(r.list_pairs, r.interacting_pairs);
  EXPECT_EQ(r.wall_force.size(), walls.size());
  for (size_t w = 0; w < walls.size() && w < r.wall_force.size(); ++w) {
    if (all_touch) EXPECT_GT(norm(ref.wall_force[w]), 0.0) << "wall " << walls[w].name << " is touched";
    double wscale = 0;  // the wall's load: sum of its pair force magnitudes
    for (int p = 0; p < s.count(); ++p) wscale += scale.force[p];
    EXPECT_LE(norm(r.wall_force[w] - ref.wall_force[w]), kRel * wscale + kAbs) << "wall " << walls[w].name;
  }
  return ref;
}

std::unique_ptr<Backend> cpu_backend(const PlateletTemplate& t, const LawTable& law, const Box& box,
                                     const std::vector<Wall>& walls, const PlateletState& s, int threads) {
  auto b = make_cpu_backend();
  b->initialize(make_setup(t, law, box, walls, threads), s);
  return b;
}

class NeighbourLists : public BackendTest {
 public:
  std::unique_ptr<Backend> backend(const PlateletTemplate& t, const LawTable& law, const Box& box,
                                   const std::vector<Wall>& walls, const PlateletState& s, int threads) const {
    auto b = make();
    b->initialize(make_setup(t, law, box, walls, threads), s);
    return b;
  }
};

}  // namespace

TEST(Neighbours, DenseConfigurationIsDenseAndValid) {
  const PlateletTemplate& t = default_template();
  const PlateletState& s = free_space_config();
  ASSERT_GE(s.count(), 20);
  const double smin = min_separation_of_state(t, s, Box{});
  EXPECT_GE(smin, 0.0006);  // um: no pathological overlaps (the law is clamped below 0.0002)
  EXPECT_LT(smin, 0.0025);  // but some pairs are close, deep in the repulsive part of the law
}

TEST_P(NeighbourLists, ForcesMatchBruteForceInFreeSpace) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const PlateletState& s = free_space_config();
  auto b = backend(t, law, Box{}, {}, s, 2);
  const ReferenceForces ref = expect_matches_reference(*this, *b, t, law, Box{}, {});
  // All three classes take part, in numbers.
  EXPECT_GT(ref.class_pairs[static_cast<int>(LawClass::FF)], 1000);
  EXPECT_GT(ref.class_pairs[static_cast<int>(LawClass::EF)], 10);
  EXPECT_GT(ref.class_pairs[static_cast<int>(LawClass::EE)], 0);
}

TEST_P(NeighbourLists, ForcesMatchBruteForceInPeriodicBox) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const PeriodicScene& c = periodic_config();
  ASSERT_GE(c.state.count(), 20);
  // Interacting pairs that are neighbours only through the boundary (raw centre distance > half a period).
  int across = 0;
  const Vec3 L = c.box.length();
  for (int p = 0; p < c.state.count(); ++p)
    for (int q = p + 1; q < c.state.count(); ++q) {
      const Vec3 d = c.state.pos[q] - c.state.pos[p];
      const bool wraps = std::fabs(d.x) > 0.5 * L.x || std::fabs(d.y) > 0.5 * L.y || std::fabs(d.z) > 0.5 * L.z;
      if (wraps && min_surface_separation(t, c.state.pos[p], c.state.quat[p], c.state.pos[q], c.state.quat[q], c.box) <
                       law.shape.cutoff)
        ++across;
    }
  EXPECT_GE(across, 5) << "pairs across the periodic boundary";
  auto b = backend(t, law, c.box, {}, c.state, 2);
  const ReferenceForces ref = expect_matches_reference(*this, *b, t, law, c.box, {});
  // Without the periodic images the forces would differ: the test is sensitive to the boundary.
  const ReferenceForces open = reference_forces(t, law, c.state, Box{}, {});
  EXPECT_GT(ref.pairs, open.pairs);
}

TEST_P(NeighbourLists, ForcesMatchBruteForceWithWalls) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const PlateletState& s = free_space_config();
  const std::vector<Wall> walls = walls_around(t, s);
  auto b = backend(t, law, Box{}, walls, s, 2);
  const ReferenceForces ref = expect_matches_reference(*this, *b, t, law, Box{}, walls);
  EXPECT_GT(ref.class_pairs[static_cast<int>(LawClass::FW)] + ref.class_pairs[static_cast<int>(LawClass::EW)], 10);
}

TEST(Neighbours, OneAndTwoThreadsAgree) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const PlateletState& s = free_space_config();
  const std::vector<Wall> walls = walls_around(t, s);
  auto b1 = cpu_backend(t, law, Box{}, walls, s, 1);
  auto b2 = cpu_backend(t, law, Box{}, walls, s, 2);
  auto b2again = cpu_backend(t, law, Box{}, walls, s, 2);
  PlateletState s1, s2, s2b;
  b1->download(s1);
  b2->download(s2);
  b2again->download(s2b);
  const LoadScale scale = load_scale(t, law, s1, Box{}, walls);
  const double fscale = max_norm(s1.force);
  ASSERT_GT(fscale, 1.0);
  double worst = 0;
  for (int p = 0; p < s.count(); ++p) {
    // Different thread counts sum in different orders: equal to 1e-14 of each platelet's load.
    EXPECT_LE(norm(s1.force[p] - s2.force[p]), 1e-14 * scale.force[p]) << "platelet " << p;
    EXPECT_LE(norm(s1.torque[p] - s2.torque[p]), 1e-14 * scale.torque[p]) << "platelet " << p;
    worst = std::max(worst, norm(s1.force[p] - s2.force[p]) / scale.force[p]);
    // A fixed thread count is bitwise reproducible (per-thread accumulators summed in thread order).
    EXPECT_EQ(s2.force[p].x, s2b.force[p].x);
    EXPECT_EQ(s2.force[p].y, s2b.force[p].y);
    EXPECT_EQ(s2.force[p].z, s2b.force[p].z);
    EXPECT_EQ(s2.torque[p].x, s2b.torque[p].x);
    EXPECT_EQ(s2.torque[p].y, s2b.torque[p].y);
    EXPECT_EQ(s2.torque[p].z, s2b.torque[p].z);
  }
  std::cout << "  1 vs 2 threads: worst force difference relative to the platelet's load " << worst << "\n";
  const StepReport r1 = b1->report(), r2 = b2->report();
  for (size_t w = 0; w < walls.size(); ++w) EXPECT_LE(norm(r1.wall_force[w] - r2.wall_force[w]), 1e-14 * fscale);
}

// Moves every platelet by a known displacement bound per step (translation and rotation) and checks the Verlet
// list is kept while the bound stays under skin/2 and rebuilt once it exceeds it, with forces exact throughout.
// The list's keep/rebuild decisions are the CPU backend's (relative motion of each platelet pair against the skin);
// another backend has its own, so there only the forces are checked after each step, and that it rebuilt.
void check_rebuild_path(const BackendTest& bt, const PlateletState& s0, const Box& box, const std::vector<Wall>& walls) {
  const bool cpu = bt.is_cpu();
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  // A tiny step with velocities to match: the moves are the same per step, but the kicks of the clamp-range forces
  // the moves provoke (1e9 nN) displace by ~1e-6 um a step instead of ~1 um (at dt 1e-5 us that blew the platelets
  // apart, and the GPU's rigid path refused a step larger than any skin).
  const double skin = 0.005, half = 0.5 * skin, dt = 1e-8;
  PlateletState s = s0;
  std::mt19937_64 rng(77);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int p = 0; p < s.count(); ++p) {
    Vec3 u{g(rng), g(rng), g(rng)}, w{g(rng), g(rng), g(rng)};
    u = (1.0 / norm(u)) * u;
    w = (1.0 / norm(w)) * w;
    // Per step: translation 0.3 * skin/2, rotation moving the outermost sphere by <= 0.45 * skin/2.
    s.vel[p] = (0.3 * half / dt) * u;
    const Vec3 omega = (0.45 * half / (t.bounding_radius * dt)) * w;
    const Vec3 wb = transpose_mul(rotation_matrix(s.quat[p]), omega);
    s.angmom[p] = {t.inertia.x * wb.x, t.inertia.y * wb.y, t.inertia.z * wb.z};
  }
  auto b = bt.make();
  b->initialize(make_setup(t, law, box, walls, 2, skin), s);
  const ReferenceForces r0 = expect_matches_reference(bt, *b, t, law, box, walls);
  const long long rebuilds0 = b->report().rebuilds;
  Dynamics dyn;
  dyn.dt = dt;
  // The moves bring some pairs to the clamp: a platelet's sum of force magnitudes then reaches ~1e9 nN, beyond the
  // range of a fixed-point mode's accumulators (2^25 nN). There the backend must say so (StepReport::
  // sum_out_of_range) and its forces are not comparable; the pair counts still are. The flag is conservative
  // (kernels/cuda/kernels.hpp): it must stay off while every platelet's magnitude sum is below 2^20 nN, and
  // where it is off the forces must match.
  auto check_moved = [&]() {
    if (!bt.param().fixed || bt.is_cpu()) return expect_matches_reference(bt, *b, t, law, box, walls, true);
    constexpr double kRange = 33554432.0, kQuiet = 1048576.0;  // 2^25 and 2^20 nN (or nN um)
    PlateletState s1;
    b->download(s1);
    const ReferenceForces ref = reference_forces(t, law, s1, box, walls);
    const LoadScale scale = load_scale(t, law, s1, box, walls);
    double largest = 0;
    for (int p = 0; p < s1.count(); ++p) largest = std::max({largest, scale.force[p], scale.torque[p]});
    const bool flagged = b->report().sum_out_of_range;
    std::cout << "  fixed point: largest per-platelet sum of magnitudes " << largest << " (range " << kRange
              << "), out of range " << flagged << "\n";
    if (largest < kQuiet) EXPECT_FALSE(flagged) << "a false out-of-range flag";
    if (largest > kRange) EXPECT_TRUE(flagged) << "sums beyond the fixed-point range went unreported";
    if (!flagged) return expect_matches_reference(bt, *b, t, law, box, walls, true);
    if (!bt.param().mixed) EXPECT_EQ(b->report().interacting_pairs, ref.pairs);
    return ref;
  };
  b->advance(1, dyn);  // displacement bound 0.75 * skin/2 since the last rebuild: list kept
  if (cpu) EXPECT_EQ(b->report().rebuilds, rebuilds0);
  const ReferenceForces r1 = check_moved();
  EXPECT_NE(r1.pairs, r0.pairs) << "sphere pairs entered or left the cutoff on the kept list";
  b->advance(1, dyn);  // 1.5 * skin/2: rebuilt
  if (cpu) EXPECT_EQ(b->report().rebuilds, rebuilds0 + 1);
  const ReferenceForces r2 = check_moved();
  EXPECT_NE(r2.pairs, r1.pairs);
  b->advance(3, dyn);  // and on: one more rebuild every second step
  EXPECT_GE(b->report().rebuilds, rebuilds0 + (cpu ? 2 : 1));
  check_moved();
}

TEST_P(NeighbourLists, RebuildPathFreeSpaceWithWalls) {
  const PlateletState& s = free_space_config();
  // Walls 0.002-0.003 um away: platelets moving outwards by up to 0.0024 um per step would cross them, so
  // take them 0.006 um further out (still within cutoff + skin of the list).
  std::vector<Wall> walls = walls_around(default_template(), s);
  walls[0].point.z -= 0.006;
  walls[1].point -= 0.006 * walls[1].normal;
  walls[2].radius += 0.006;
  check_rebuild_path(*this, s, Box{}, walls);
}

TEST_P(NeighbourLists, RebuildPathPeriodic) {
  const PeriodicScene& c = periodic_config();
  check_rebuild_path(*this, c.state, c.box, {});
}

// Newton's third law including torques: for an isolated pair, F_a + F_b = 0 and the total torque about a common
// point, T_a + x_a x F_a + T_b + x_b x F_b, vanishes. The pair sits far from the origin so the lever arms matter.
TEST_P(NeighbourLists, IsolatedPairForceAndTorqueCancel) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  const Vec3 far{3.0, -2.0, 5.0};
  struct Pose {
    Vec3 dir;  // from a's centre towards b's
    Quat qb;
    double sep;
    const char* what;
  };
  const Quat edge_on = quat_from_axis_angle({1, 0, 0}, 0.5 * M_PI);
  const Quat tilt = normalized(quat_from_axis_angle({0.6, 0.8, 0}, 0.31) * quat_from_axis_angle({0, 0, 1}, 0.7));
  const std::vector<Pose> poses = {
      {{0.07, -0.03, 1.0}, quat_from_axis_angle({0, 0, 1}, 0.4), 0.0022, "FF, offset and twisted"},
      {{0.05, 0.02, 1.0}, edge_on, 0.002, "EF, edge-on over the face"},
      {{0.03, 1.0, 0.0}, quat_from_axis_angle({0, 0, 1}, 0.01), 0.0015, "EE, coplanar edges"},
      {{0.3, 0.2, 0.1}, tilt, 0.0012, "tilted, mixed classes"},
  };
  for (const auto& pose : poses) {
    PlateletState s;
    s.add(far, {1, 0, 0, 0});
    s.add(place_at_separation(t, far, {1, 0, 0, 0}, pose.qb, pose.dir, pose.sep), pose.qb);
    auto b = backend(t, law, Box{}, {}, s, 2);
    PlateletState o;
    b->download(o);
    const Vec3 fsum = o.force[0] + o.force[1];
    const Vec3 tsum = o.torque[0] + cross(o.pos[0], o.force[0]) + o.torque[1] + cross(o.pos[1], o.force[1]);
    const double fs = norm(o.force[0]);
    const double ts = norm(o.torque[0]) + norm(cross(o.pos[0], o.force[0]));
    EXPECT_GT(fs, 0.01) << pose.what;
    EXPECT_GT(b->report().interacting_pairs, 0) << pose.what;
    EXPECT_LE(norm(fsum), tol(1e-13, fs)) << pose.what;
    EXPECT_LE(norm(tsum), tol(1e-13, ts)) << pose.what;
  }
}

CLAYDEM_BACKEND_TESTS(NeighbourLists);
