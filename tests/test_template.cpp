// The platelet template: counts, jitter, no coincident spheres, mass and inertia of the prism, and the external
// (CSV) template path through finalize_external_template.
#include <gtest/gtest.h>

#include <cmath>

#include "config_io.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;

TEST(Template, DefaultCounts) {
  const PlateletTemplate& t = default_template();
  EXPECT_EQ(t.count_kind(kFace), 631);  // 1 + 3 n (n + 1) with n = 14 rings: an aligned hexagonal patch
  EXPECT_EQ(t.count_kind(kEdge), 150);  // 6 edges x 25
  EXPECT_EQ(t.count(), 781);
  EXPECT_EQ(t.radius.size(), 781u);
  EXPECT_EQ(t.unjittered.size(), 781u);
  for (int i = 0; i < t.count(); ++i)
    EXPECT_DOUBLE_EQ(t.radius[i], t.kind[i] == kFace ? 0.02 : 0.01) << "sphere " << i;
}

TEST(Template, InteriorFaceSpheresJitteredPerimeterNot) {
  const TemplateParams p;
  const PlateletTemplate& t = default_template();
  int interior = 0, perimeter = 0;
  double dmin = INFINITY, dmax = 0;
  for (int i = 0; i < t.count(); ++i) {
    const double d = norm(t.offset[i] - t.unjittered[i]);
    if (t.kind[i] == kEdge) {
      EXPECT_EQ(d, 0.0) << "edge sphere " << i << " is never jittered";
      EXPECT_NEAR(std::fabs(t.offset[i].z), p.edge_stagger, 1e-15);
      continue;
    }
    EXPECT_EQ(t.offset[i].z, 0.0) << "face spheres lie on the mid-plane";
    if (t.perimeter[i]) {
      ++perimeter;
      EXPECT_EQ(d, 0.0) << "perimeter face sphere " << i;
    } else {
      ++interior;
      dmin = std::min(dmin, d);
      dmax = std::max(dmax, d);
    }
  }
  EXPECT_EQ(perimeter, 6 * 14);
  EXPECT_EQ(interior, 631 - 6 * 14);
  // Every interior sphere moved (at least 0.1 jitter by construction), never beyond the jitter radius.
  EXPECT_GE(dmin, 0.1 * p.jitter * (1 - 1e-12));
  EXPECT_LE(dmax, p.jitter * (1 + 1e-12));
  // The lattice positions themselves are a regular lattice: nearest lattice neighbours exactly face_spacing.
  double lmin = INFINITY;
  for (int i = 0; i < t.count(); ++i)
    for (int j = i + 1; j < t.count(); ++j)
      if (t.kind[i] == kFace && t.kind[j] == kFace) lmin = std::min(lmin, norm(t.unjittered[i] - t.unjittered[j]));
  EXPECT_NEAR(lmin, p.face_spacing, 1e-12);
}

TEST(Template, JitterDisabledGivesTheLattice) {
  TemplateParams p;
  p.jitter_enabled = false;
  const PlateletTemplate t = make_hexagonal_platelet(p);
  EXPECT_EQ(t.count(), 781);
  for (int i = 0; i < t.count(); ++i) EXPECT_EQ(norm(t.offset[i] - t.unjittered[i]), 0.0);
  // A different seed gives a different jitter, the same seed the same.
  TemplateParams p2;
  p2.seed = 99;
  const PlateletTemplate t2 = make_hexagonal_platelet(p2), t3 = make_hexagonal_platelet(p2);
  double diff = 0, same = 0;
  for (int i = 0; i < t2.count(); ++i) {
    diff = std::max(diff, norm(t2.offset[i] - default_template().offset[i]));
    same = std::max(same, norm(t2.offset[i] - t3.offset[i]));
  }
  EXPECT_GT(diff, 1e-3);
  EXPECT_EQ(same, 0.0);
}

TEST(Template, NoTwoSpheresCoincide) {
  const PlateletTemplate& t = default_template();
  const TemplateParams p;
  for (int v = 0; v < t.variants; ++v) {
    const Vec3* o = t.offsets(v);
    double min_centres = INFINITY, min_face_face = INFINITY;
    for (int i = 0; i < t.count(); ++i)
      for (int j = i + 1; j < t.count(); ++j) {
        const double d = norm(o[i] - o[j]);
        min_centres = std::min(min_centres, d);
        if (t.kind[i] == kFace && t.kind[j] == kFace) min_face_face = std::min(min_face_face, d);
      }
    // Jitter < spacing/2 keeps face centres at least spacing - 2 jitter apart; edge spheres are 0.0196 um
    // apart along an edge (and staggered), and clear of the face lattice.
    EXPECT_GE(min_face_face, p.face_spacing - 2 * p.jitter) << "variant " << v;
    EXPECT_GT(min_centres, 0.0) << "variant " << v;
    // Every sphere lies within the nominal hexagon (corner radius 0.5 um) and the slab of the thickness.
    for (int i = 0; i < t.count(); ++i) {
      EXPECT_LE(std::hypot(o[i].x, o[i].y) + t.radius[i], 0.5 + 1e-12);
      EXPECT_LE(std::fabs(o[i].z) + t.radius[i], 0.02 + 1e-12);
    }
  }
  EXPECT_NEAR(t.bounding_radius, 0.5, 0.02);
}

TEST(Template, VariantsDifferOnlyInTheInteriorJitter) {
  const PlateletTemplate& t = default_template();
  const TemplateParams p;
  ASSERT_EQ(t.variants, p.variants);
  ASSERT_EQ(t.offset.size(), static_cast<size_t>(t.variants) * t.count());
  for (int v = 1; v < t.variants; ++v) {
    const Vec3* o = t.offsets(v);
    double dmin = INFINITY, dmax = 0, from_v0 = INFINITY;
    for (int i = 0; i < t.count(); ++i) {
      const double d = norm(o[i] - t.unjittered[i]);
      if (t.kind[i] == kEdge || t.perimeter[i]) {
        EXPECT_EQ(o[i].x, t.offset[i].x);  // edge and perimeter spheres are shared by all variants
        EXPECT_EQ(o[i].y, t.offset[i].y);
        EXPECT_EQ(o[i].z, t.offset[i].z);
        continue;
      }
      EXPECT_EQ(o[i].z, 0.0);
      dmin = std::min(dmin, d);
      dmax = std::max(dmax, d);
      from_v0 = std::min(from_v0, norm(o[i] - t.offset[i]));
    }
    EXPECT_GE(dmin, 0.1 * p.jitter * (1 - 1e-12)) << "variant " << v;
    EXPECT_LE(dmax, p.jitter * (1 + 1e-12)) << "variant " << v;
    EXPECT_GT(from_v0, 0.0) << "variant " << v << ": some interior sphere sits where variant 0 has it";
  }
  // A platelet's variant is fixed by its stable id.
  EXPECT_EQ(template_variant(0, 16), 0);
  EXPECT_EQ(template_variant(17, 16), 1);
  EXPECT_EQ(template_variant(17, 1), 0);
  EXPECT_EQ(t.offsets_of_platelet(33), t.offsets(1));
  // One variant is the single shared template: the same spheres as variant 0 of the default.
  TemplateParams one;
  one.variants = 1;
  const PlateletTemplate t1 = make_hexagonal_platelet(one);
  ASSERT_EQ(t1.offset.size(), static_cast<size_t>(t1.count()));
  for (int i = 0; i < t1.count(); ++i) EXPECT_EQ(norm(t1.offset[i] - t.offset[i]), 0.0);
  TemplateParams bad;
  bad.variants = 0;
  EXPECT_THROW(make_hexagonal_platelet(bad), std::invalid_argument);
  bad.variants = kMaxTemplateVariants + 1;
  EXPECT_THROW(make_hexagonal_platelet(bad), std::invalid_argument);
}

TEST(Template, MassAndInertiaOfThePrism) {
  const PlateletTemplate& t = default_template();
  const double R = 0.5, th = 0.04;
  const double area = 1.5 * std::sqrt(3.0) * R * R;  // six equilateral triangles of side R
  EXPECT_NEAR(area * th, 0.025981, 1e-6);             // design section 2: 0.02598 um^3
  EXPECT_NEAR(t.mass, 2.6 * area * th, 1e-15);
  EXPECT_NEAR(t.mass, 0.0675, 1e-4);
  EXPECT_EQ(t.inertia_source, "prism");
  // Independent check: midpoint quadrature of x^2 and y^2 over the hexagon (corners on the x axis).
  const int n = 1500;
  double sxx = 0, syy = 0, cnt = 0;
  const double h = std::sqrt(3.0) / 2 * R;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const double x = -R + 2 * R * (i + 0.5) / n, y = -h + 2 * h * (j + 0.5) / n;
      // Inside a regular hexagon with corners at (+-R, 0): |y| <= h and sqrt(3)|x| + |y| <= sqrt(3) R.
      if (std::fabs(y) > h || std::sqrt(3.0) * std::fabs(x) + std::fabs(y) > std::sqrt(3.0) * R) continue;
      sxx += x * x;
      syy += y * y;
      cnt += 1;
    }
  const double mxx = sxx / cnt, myy = syy / cnt;  // per unit mass
  const double Ix = t.mass * (myy + th * th / 12), Iy = t.mass * (mxx + th * th / 12), Iz = t.mass * (mxx + myy);
  EXPECT_NEAR(t.inertia.x / Ix, 1.0, 2e-4);
  EXPECT_NEAR(t.inertia.y / Iy, 1.0, 2e-4);
  EXPECT_NEAR(t.inertia.z / Iz, 1.0, 2e-4);
  // The sphere centroid sits at the origin up to the jitter's average (<< one sphere radius).
  Vec3 c{0, 0, 0};
  for (const auto& o : t.offset) c += o;
  c = (1.0 / t.count()) * c;
  EXPECT_LT(norm(c), 1e-3);
}

TEST(Template, RejectsImpossibleParameters) {
  TemplateParams p;
  p.jitter = 0.5 * p.face_spacing;
  EXPECT_THROW(make_hexagonal_platelet(p), std::invalid_argument);
  TemplateParams q;
  q.face_spacing = 0.6;
  EXPECT_THROW(make_hexagonal_platelet(q), std::invalid_argument);
}

// A hand-made asymmetric clump: equal spheres at (+-a, 0, 0) and (0, +-b, 0), shifted off the origin. With
// mass m spread over four equal spheres, the inertia about the centre is known in closed form.
TEST(Template, FinalizeExternalTemplateHandMadeClump) {
  const double a = 0.3, b = 0.1, r = 0.02, m = 2.0;
  const Vec3 shift{5.0, -6.0, 7.0};
  PlateletTemplate t;
  for (Vec3 p : {Vec3{a, 0, 0}, Vec3{-a, 0, 0}, Vec3{0, b, 0}, Vec3{0, -b, 0}}) {
    t.offset.push_back(p + shift);
    t.unjittered.push_back(p + shift);
    t.radius.push_back(r);
    t.kind.push_back(kFace);
    t.perimeter.push_back(0);
  }
  finalize_external_template(t, m);
  const double self = 0.4 * m * r * r;  // each sphere's own inertia, summed
  // About x: the b-spheres contribute; about y: the a-spheres; about z: all four. Ascending order.
  EXPECT_NEAR(t.inertia.x, 0.5 * m * b * b + self, 1e-14);
  EXPECT_NEAR(t.inertia.y, 0.5 * m * a * a + self, 1e-14);
  EXPECT_NEAR(t.inertia.z, 0.5 * m * (a * a + b * b) + self, 1e-14);
  EXPECT_EQ(t.mass, m);
  EXPECT_EQ(t.inertia_source, "spheres");
  Vec3 c{0, 0, 0};
  for (const auto& o : t.offset) c += o;
  EXPECT_LT(norm(c), 1e-14);
  EXPECT_NEAR(t.bounding_radius, a + r, 1e-14);
  // Principal axes: the long pair (a) lies on the axis of the smallest moment (body x), the short pair on y.
  int on_x = 0, on_y = 0;
  for (const auto& o : t.offset) {
    on_x += std::fabs(std::fabs(o.x) - a) < 1e-12 && std::fabs(o.y) < 1e-12 && std::fabs(o.z) < 1e-12;
    on_y += std::fabs(std::fabs(o.y) - b) < 1e-12 && std::fabs(o.x) < 1e-12 && std::fabs(o.z) < 1e-12;
  }
  EXPECT_EQ(on_x, 2);
  EXPECT_EQ(on_y, 2);
}

// The default template through the CSV exchange format and back: same mass, COM at the origin, principal
// ordering with the normal as the largest axis, and the same sphere geometry up to a rigid motion.
TEST(Template, CsvRoundTripThroughFinalize) {
  const PlateletTemplate& t = default_template();
  TempDir dir("template");
  const std::string path = dir.file("template.csv");
  write_template_csv(path, t);
  PlateletTemplate u = read_template_csv(path);
  ASSERT_EQ(u.count(), t.count());
  EXPECT_EQ(u.count_kind(kFace), 631);
  EXPECT_EQ(u.count_kind(kEdge), 150);
  for (int i = 0; i < t.count(); ++i) {
    EXPECT_EQ(u.offset[i].x, t.offset[i].x);
    EXPECT_EQ(u.offset[i].z, t.offset[i].z);
    EXPECT_EQ(u.radius[i], t.radius[i]);
  }
  finalize_external_template(u, t.mass);
  EXPECT_EQ(u.mass, t.mass);
  // The normal (largest moment) is z; the in-plane axes are the principal ones nearest the file's x and y.
  EXPECT_LE(u.inertia.x, u.inertia.z);
  EXPECT_LE(u.inertia.y, u.inertia.z);
  // The normal is the axis of the largest moment; in-plane moments nearly equal (hexagonal symmetry, broken only
  // by the jitter), and a thin plate obeys I_z ~ I_x + I_y.
  EXPECT_NEAR(u.inertia.y / u.inertia.x, 1.0, 0.01);
  EXPECT_NEAR(u.inertia.z / (u.inertia.x + u.inertia.y), 1.0, 0.05);
  // The clump's own inertia is ~11% below the prism's: most of its volume is in face spheres inside a lattice
  // hexagon of corner radius 0.468 um, not 0.5 um (the reason the generator uses the prism, design section 2).
  EXPECT_NEAR(u.inertia.z / t.inertia.z, 0.89, 0.03);
  Vec3 c{0, 0, 0};
  double vol = 0;
  for (int i = 0; i < u.count(); ++i) {
    const double v = std::pow(u.radius[i], 3);
    c += v * u.offset[i];
    vol += v;
  }
  EXPECT_LT(norm((1.0 / vol) * c), 1e-15);
  // Face spheres stay in one plane (z = const after the rotation into principal axes).
  double zf_min = INFINITY, zf_max = -INFINITY;
  for (int i = 0; i < u.count(); ++i)
    if (u.kind[i] == kFace) {
      zf_min = std::min(zf_min, u.offset[i].z);
      zf_max = std::max(zf_max, u.offset[i].z);
    }
  EXPECT_LT(zf_max - zf_min, 1e-9);
  EXPECT_NEAR(u.thickness, 0.04, 1e-9);
  // Rigid motion: distances between spheres are unchanged.
  for (int i = 0; i < t.count(); i += 37)
    for (int j = i + 1; j < t.count(); j += 53)
      EXPECT_NEAR(norm(u.offset[i] - u.offset[j]), norm(t.offset[i] - t.offset[j]), 1e-13);
  // The recorded move takes the body frame back to the file's: r_file = file_com + R(file_axes) b, exactly the
  // spheres as written (the generated template's sphere centroid is off its origin by the jitter, < 1e-3 um).
  EXPECT_TRUE(u.reframed());
  EXPECT_LT(norm(u.file_com), 1e-3);
  for (int i = 0; i < t.count(); ++i) EXPECT_LT(norm(u.file_com + rotate(u.file_axes, u.offset[i]) - t.offset[i]), 1e-15);
  // The VTK export writes one point per sphere.
  write_template_vtk(dir.file("template.vtk"), t);
  const std::string vtk = read_text(dir.file("template.vtk"));
  EXPECT_NE(vtk.find("POINTS 781 double"), std::string::npos);
}
