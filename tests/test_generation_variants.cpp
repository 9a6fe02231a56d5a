// The generator's no-overlap promise with the spheres the backends actually use: platelet id i has template
// variant i % variants, so the brute-force separations here take each platelet's own variant (the other
// overlap test, Experiment.GenerationHitsTheSolidFractionWithoutOverlap, measures with variant 0 for all).
#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <sstream>

#include "case.hpp"
#include "scene.hpp"
#include "test_helpers.hpp"

namespace claydem::test {

Case experiment_case_from_text(const std::string& text, const std::string& name);  // test_experiment.cpp

namespace {

double pair_gap(const PlateletTemplate& t, const PlateletState& s, int a, int b, const Box& box) {
  const Vec3 d = min_img(s.pos[b] - s.pos[a], box);
  if (norm(d) > 2 * t.bounding_radius + 0.05) return INFINITY;
  const Mat3 Ra = rotation_matrix(s.quat[a]), Rb = rotation_matrix(s.quat[b]);
  const Vec3* oa = t.offsets(template_variant(s.id[a], t.variants));
  const Vec3* ob = t.offsets(template_variant(s.id[b], t.variants));
  double best = INFINITY;
  for (int i = 0; i < t.count(); ++i) {
    const Vec3 pa = Ra * oa[i];
    for (int j = 0; j < t.count(); ++j) best = std::min(best, norm(d + Rb * ob[j] - pa) - t.radius[i] - t.radius[j]);
  }
  return best;
}

void expect_no_overlap_with_variants(const Case& c) {
  const PlateletTemplate t = make_template(c);
  ASSERT_EQ(t.variants, 16);
  const Scene sc = build_scene(c, t);
  ASSERT_GE(sc.state.count(), 16) << "every variant must occur";
  std::set<int> used;
  for (int id : sc.state.id) used.insert(template_variant(id, t.variants));
  EXPECT_EQ(used.size(), 16u);
  double closest = INFINITY;
  for (int a = 0; a < sc.state.count(); ++a)
    for (int b = a + 1; b < sc.state.count(); ++b) {
      const double g = pair_gap(t, sc.state, a, b, sc.box);
      closest = std::min(closest, g);
      EXPECT_GE(g, c.scene.min_separation) << "ids " << sc.state.id[a] << " and " << sc.state.id[b];
    }
  EXPECT_LT(closest, 10 * c.scene.min_separation) << "the scene is too dilute to test anything";
  for (int p = 0; p < sc.state.count(); ++p) {
    const Mat3 R = rotation_matrix(sc.state.quat[p]);
    const Vec3* off = t.offsets(template_variant(sc.state.id[p], t.variants));
    for (const Wall& w : sc.walls)
      for (int i = 0; i < t.count(); ++i) {
        Vec3 dir;
        const double r = wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, sc.state.pos[p] + R * off[i],
                                         t.radius[i], dir);
        ASSERT_GE(r, c.scene.min_separation) << "id " << sc.state.id[p] << " sphere " << i << " wall " << w.name;
      }
  }
}

}  // namespace

TEST(GenerationVariants, CylinderAtTheCISolidFractionHasNoOverlapWithEachPlateletsVariant) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nseed = 5\n[scene]\nsource = \"random\"\nsolid_fraction = 0.06\nmin_separation = 0.02\n"
    << "[scene.container]\ntype = \"cylinder\"\ndiameter = 2.4\nheight = 3.0\n";
  expect_no_overlap_with_variants(experiment_case_from_text(o.str(), "variants_cyl.toml"));
}

TEST(GenerationVariants, DensePeriodicBoxHasNoOverlapWithEachPlateletsVariant) {
  // A periodic box 2.5 x 2.5 x 1.5 um at solid fraction 0.12, a small separation: many near contacts, across
  // the periodic faces too.
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nseed = 7\n[scene]\nsource = \"random\"\nsolid_fraction = 0.12\nmin_separation = 0.005\n"
    << "[scene.periodic]\nlo = [0.0, 0.0, 0.0]\nhi = [2.5, 2.5, 1.5]\n";
  expect_no_overlap_with_variants(experiment_case_from_text(o.str(), "variants_box.toml"));
}

}  // namespace claydem::test
