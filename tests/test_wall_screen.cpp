// The whole-platelet wall screen (platelet_wall_gap_bound, claydem/system.hpp), which the lean GPU step uses to skip
// a wall item before reading its spheres: checked here against every sphere of the template, for planes and the
// inside of a cylinder, in random orientations. A bound above a sphere's true gap would drop a touching sphere's
// force; a bound far below it would skip nothing.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "case.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"
#include "scene.hpp"

using namespace claydem;

namespace {

struct Gap {
  double bound, exact;
};

// The bound and the smallest true gap (wall_separation over every sphere of platelet id's variant).
Gap gaps(const PlateletTemplate& t, int id, int type, Vec3 point, Vec3 normal, double wr, Vec3 x0, Quat q) {
  double exy = 0, ez = 0;
  body_cylinder_extents(t, exy, ez);
  const Mat3 R = rotation_matrix(q);
  Gap g{platelet_wall_gap_bound(type, point, normal, wr, R, x0, exy, ez, t.max_radius), 1e300};
  const Vec3* off = t.offsets_of_platelet(id);
  for (int i = 0; i < t.count(); ++i) {
    Vec3 dir;
    g.exact = std::min(g.exact, wall_separation(type, point, normal, wr, x0 + R * off[i], t.radius[i], dir));
  }
  return g;
}

}  // namespace

TEST(WallScreen, BoundNeverExceedsTheNearestSphereAndSkipsMostItemsThatTouchNothing) {
  Case c;
  const PlateletTemplate t = make_template(c);
  ASSERT_GT(t.variants, 1);
  double exy = 0, ez = 0;
  body_cylinder_extents(t, exy, ez);
  EXPECT_GT(exy, 0.4);  // the hexagon's corners, about half the diameter
  EXPECT_LT(ez, 0.5 * t.thickness);
  const double cut = 0.010, reach = t.bounding_radius + cut + 0.05;  // a wall item: bounding sphere + skin
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  // type 0: the plane z = 0.3 with normal (0.6, 0, 0.8); type 1: the inside of a cylinder of radius 4 about z.
  const Vec3 pn{0.6, 0.0, 0.8}, pp{0.0, 0.0, 0.3};
  for (int type : {0, 1}) {
    int items = 0, touching = 0, apart = 0, skipped = 0;
    double worst = -1e300, tight = 1e300;
    for (int k = 0; k < 4000; ++k) {
      const int id = k % 37;
      const Quat q = random_quaternion(u(rng), u(rng), u(rng));
      const double d = reach * u(rng);  // the centre's distance from the wall, within an item's reach
      Vec3 x0;
      if (type == 0) {
        x0 = pp + d * pn;  // where along the plane does not matter
      } else {
        const double a = 2 * M_PI * u(rng);
        x0 = Vec3{(4.0 - d) * std::cos(a), (4.0 - d) * std::sin(a), u(rng)};
      }
      const Gap g = type == 0 ? gaps(t, id, 0, pp, pn, 0, x0, q) : gaps(t, id, 1, Vec3{0, 0, 0}, Vec3{0, 0, 1}, 4.0, x0, q);
      ++items;
      worst = std::max(worst, g.bound - g.exact);  // must stay <= 0 (to rounding)
      tight = std::min(tight, g.exact - g.bound);
      if (g.exact < cut) ++touching;
      else ++apart, skipped += g.bound >= cut;
      if (g.bound >= cut) ASSERT_GE(g.exact, cut) << "type " << type << " item " << k << " would drop a touching sphere";
    }
    std::cout << "[wall screen] " << (type == 0 ? "plane" : "cylinder") << ": " << items << " items, " << touching
              << " touching, " << apart << " apart, " << skipped << " of them skipped; bound - exact at most " << worst
              << " um, closest " << tight << " um\n";
    EXPECT_LE(worst, 1e-12);
    EXPECT_GT(touching, 100);
    EXPECT_GT(apart, 1000);
    // Most apart items are skipped (measured: 86 % for the plane, 70 % for the cylinder; the bound is loose by the
    // hexagon's corners against its circumscribed circle and by the largest sphere radius).
    EXPECT_GT(skipped, 0.6 * apart) << type;
  }
}
