// Particle-scale analysis (issue 5): contact classes on constructed configurations with known answers,
// stacks, the fractal fit, the grouping against a brute-force reference, the fast contact search against an
// all-pairs search, and the [analysis] case section.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <queue>
#include <random>
#include <sstream>

#include "analysis/analysis.hpp"
#include "analysis/analysis_io.hpp"
#include "case.hpp"
#include "case_reader.hpp"

using namespace claydem;

namespace {

const PlateletTemplate& tmpl() {
  static const PlateletTemplate t = make_hexagonal_platelet(TemplateParams{});
  return t;
}

Box open_box() { return Box{}; }

AnalysisResult run(const PlateletState& s, const std::vector<Wall>& walls = {}, Box box = open_box()) {
  AnalysisOptions o;
  return analyze(tmpl(), o, s, walls, box);
}

const PlateletContact* find(const AnalysisResult& r, int a, int b) {
  for (const auto& c : r.contacts)
    if (c.a == a && c.b == b) return &c;
  return nullptr;
}

// Outer extent of the edge spheres across the flats (body frame, direction 30 degrees from a corner).
double flat_extent() {
  const double c = std::cos(M_PI / 6), s = std::sin(M_PI / 6);
  double m = 0;
  for (int k = 0; k < tmpl().count(); ++k) m = std::max(m, tmpl().offset[k].x * c + tmpl().offset[k].y * s + tmpl().radius[k]);
  return m;
}

// Smallest sphere surface separation between platelet b (pose pb, qb) and platelet a at the origin, flat.
double min_gap_brute(Vec3 pb, Quat qb) {
  const auto& t = tmpl();
  double g = 1e300;
  for (int i = 0; i < t.count(); ++i)
    for (int j = 0; j < t.count(); ++j) {
      const Vec3 xb = pb + rotate(qb, t.offset[j]);
      g = std::min(g, norm(xb - t.offset[i]) - t.radius[i] - t.radius[j]);
    }
  return g;
}

}  // namespace

TEST(Analysis, ThreeParallelPlateletsMakeOneStackAndAFourthIsNotCohesive) {
  const double th = tmpl().thickness;
  ASSERT_NEAR(th, 0.04, 1e-12);
  PlateletState s;
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add({0, 0, th + 0.0018}, {1, 0, 0, 0});
  s.add({0, 0, 2 * (th + 0.0018)}, {1, 0, 0, 0});
  s.add({0, 0, 2 * (th + 0.0018) + th + 0.003}, {1, 0, 0, 0});
  const AnalysisResult r = run(s);
  ASSERT_EQ(r.contacts.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    const PlateletContact* c = find(r, k, k + 1);
    ASSERT_NE(c, nullptr) << k;
    EXPECT_EQ(c->cls, kContactFF) << k;
    EXPECT_GT(c->ff, 0);
  }
  EXPECT_NEAR(find(r, 0, 1)->ff_separation, 0.0018, 1e-9);
  EXPECT_NEAR(find(r, 2, 3)->ff_separation, 0.003, 1e-9);
  EXPECT_TRUE(find(r, 0, 1)->cohesive);
  EXPECT_TRUE(find(r, 1, 2)->cohesive);
  EXPECT_FALSE(find(r, 2, 3)->cohesive);
  EXPECT_EQ(r.count[kContactFF], 3);
  EXPECT_EQ(r.cohesive_ff, 2);
  EXPECT_EQ(r.stacks, 1);
  ASSERT_EQ(r.stack_size.size(), 1u);
  EXPECT_EQ(r.stack_size[0], 3);
  EXPECT_EQ(r.free_platelets, 1);
  EXPECT_EQ(r.bodies, 2);
  EXPECT_EQ(r.stack_id[0], 0);
  EXPECT_EQ(r.stack_id[2], 0);
  EXPECT_EQ(r.stack_id[3], -1);
  EXPECT_DOUBLE_EQ(r.coordination, 2.0 * 3 / 4);
  EXPECT_EQ(r.body_contacts, 1);  // the stack and the fourth platelet
  EXPECT_DOUBLE_EQ(r.body_coordination, 1.0);
  ASSERT_EQ(r.ff_separations.size(), 3u);
}

TEST(Analysis, TJunctionIsEdgeToFace) {
  PlateletState s;
  s.add({0, 0, 0}, {1, 0, 0, 0});
  // Edge-on, normal along y, a flat edge of b 0.002 um above a's face.
  s.add({0, 0, 0.5 * tmpl().thickness + flat_extent() + 0.002}, quat_from_axis_angle({1, 0, 0}, M_PI / 2));
  // Rotate b in its plane so that a flat (not a corner) points down: body y is across the flats already.
  const AnalysisResult r = run(s);
  ASSERT_EQ(r.contacts.size(), 1u);
  EXPECT_EQ(r.contacts[0].cls, kContactEF);
  EXPECT_GT(r.contacts[0].edge_b, 0);
  EXPECT_NEAR(r.contacts[0].angle_deg, 90.0, 1e-6);
  EXPECT_EQ(r.count[kContactEF], 1);
  EXPECT_EQ(r.stacks, 0);
}

TEST(Analysis, CoplanarEdgesAreEdgeToEdge) {
  PlateletState s;
  s.add({0, 0, 0}, {1, 0, 0, 0});
  const double d = 2 * flat_extent() + 0.002;
  s.add({d * std::cos(M_PI / 6), d * std::sin(M_PI / 6), 0}, {1, 0, 0, 0});
  const AnalysisResult r = run(s);
  ASSERT_EQ(r.contacts.size(), 1u);
  EXPECT_EQ(r.contacts[0].cls, kContactEE);
  EXPECT_EQ(r.contacts[0].pairs, r.contacts[0].ee);
  EXPECT_GT(r.contacts[0].ee, 0);
  // The zig-zag rows of the two edges need not line up: the closest pair is at least the 0.002 um gap.
  EXPECT_GE(r.contacts[0].min_gap, 0.002 - 1e-9);
  EXPECT_LT(r.contacts[0].min_gap, 0.010);
}

// b lies over a with its corner near a's centre, tilted about y so that its corner is lowest: b's corner edge
// spheres and the face spheres next to them both interact with a's face.
static PlateletContact tilted_contact(double tilt_deg) {
  const Quat q = quat_from_axis_angle({0, 1, 0}, -tilt_deg * M_PI / 180);
  Vec3 p{0.5, 0, 0.1};
  for (int it = 0; it < 6; ++it) p.z += 0.002 - min_gap_brute(p, q);  // the closest pair may change: iterate
  PlateletState s;
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add(p, q);
  const AnalysisResult r = run(s);
  EXPECT_EQ(r.contacts.size(), 1u);
  return r.contacts.empty() ? PlateletContact{} : r.contacts[0];
}

TEST(Analysis, MixedContactTiltedOneDegreeIsFaceToFace) {
  const PlateletContact c = tilted_contact(1.0);
  ASSERT_GT(c.ff, 0);                 // face spheres of both interact ...
  ASSERT_GT(c.edge_a + c.edge_b, 0);  // ... and so do edge spheres: a mix
  EXPECT_NEAR(c.angle_deg, 1.0, 1e-6);
  EXPECT_NEAR(c.min_gap, 0.002, 1e-6);
  EXPECT_EQ(c.cls, kContactFF);
}

TEST(Analysis, MixedContactTiltedFiveDegreesIsEdgeToFace) {
  const PlateletContact c = tilted_contact(5.0);
  ASSERT_GT(c.ff, 0);
  ASSERT_GT(c.edge_a + c.edge_b, 0);
  EXPECT_NEAR(c.angle_deg, 5.0, 1e-6);
  EXPECT_EQ(c.cls, kContactEF);
  // The same counts with a wider tolerance are FF: the angle alone decides a mix.
  EXPECT_EQ(classify_contact(c, 6.0), kContactFF);
}

TEST(Analysis, FlatOnAWallIsFaceWallAndEdgeDownIsEdgeWall) {
  Wall bottom;
  bottom.name = "bottom";
  bottom.point = {0, 0, 0};
  bottom.normal = {0, 0, 1};
  PlateletState s;
  s.add({0, 0, 0.5 * tmpl().thickness + 0.002}, {1, 0, 0, 0});
  s.add({3, 0, flat_extent() + 0.002}, quat_from_axis_angle({1, 0, 0}, M_PI / 2));
  s.add({6, 0, 2.0}, {1, 0, 0, 0});  // far from the wall
  const AnalysisResult r = run(s, {bottom});
  ASSERT_EQ(r.wall_contacts.size(), 2u);
  EXPECT_EQ(r.wall_contacts[0].platelet, 0);
  EXPECT_EQ(r.wall_contacts[0].cls, kContactFW);
  EXPECT_GT(r.wall_contacts[0].face, 0);
  EXPECT_EQ(r.wall_contacts[1].platelet, 1);
  EXPECT_EQ(r.wall_contacts[1].cls, kContactEW);
  EXPECT_EQ(r.wall_contacts[1].face, 0);
  EXPECT_EQ(r.count[kContactFW], 1);
  EXPECT_EQ(r.count[kContactEW], 1);
  EXPECT_TRUE(r.contacts.empty());
  EXPECT_DOUBLE_EQ(r.coordination_with_walls, 2.0 / 3);
}

TEST(Analysis, FractalFitRecoversDimensionOfASyntheticPowerLaw) {
  for (double D : {2.5, 1.5}) {
    // Discrete power law: L = floor(u^(-1/D)) gives P(L >= l) = l^-D exactly.
    std::mt19937_64 rng(42);
    std::uniform_real_distribution<double> u(0, 1);
    std::vector<int> sizes;
    for (int k = 0; k < 200000; ++k) sizes.push_back(static_cast<int>(std::floor(std::pow(1 - u(rng), -1.0 / D))));
    const FractalFit f = fit_stack_sizes(sizes, 1, 20);
    EXPECT_NEAR(f.D, D, 0.1) << "points " << f.points;
    EXPECT_GE(f.points, 5);
    EXPECT_GT(f.D_stderr, 0);
    EXPECT_LT(f.D_stderr, 0.1);
    EXPECT_EQ(f.fit_lo, 1);
    EXPECT_EQ(f.count_ge[0], 200000);
  }
  // Too few sizes: no fit, reported as absent (NaN), never D = 0.
  const FractalFit none = fit_stack_sizes({1, 1, 1}, 1, 1);
  EXPECT_EQ(none.points, 1);
  EXPECT_FALSE(none.has_fit());
  EXPECT_TRUE(std::isnan(none.D));
  EXPECT_NE(describe_fit(none).find("no fit"), std::string::npos) << describe_fit(none);
}

// The default fit range keeps every size, the largest stack included (its N(>=L) is 1); the range is
// selectable at both ends and stated.
TEST(Analysis, FractalFitKeepsTheLargestStackAndItsRangeIsSelectable) {
  // Exactly N(>=L) = 16 L^-1 at L = 1, 2, 4, 8, 16: sizes 1 x8, 2 x4, 4 x2, 8 x1, 16 x1.
  std::vector<int> sizes;
  for (auto [L, n] : {std::pair{1, 8}, {2, 4}, {4, 2}, {8, 1}, {16, 1}})
    sizes.insert(sizes.end(), n, L);
  const FractalFit all = fit_stack_sizes(sizes, 1, 1);
  EXPECT_EQ(all.points, 5);
  EXPECT_EQ(all.fit_lo, 1);
  EXPECT_EQ(all.fit_hi, 16);  // the lone largest stack is in the fit
  EXPECT_NEAR(all.D, 1.0, 1e-12);
  EXPECT_NEAR(all.intercept, std::log10(16.0), 1e-12);
  EXPECT_NEAR(all.r2, 1.0, 1e-12);
  // Selected range 2..8: three points of the same line.
  const FractalFit mid = fit_stack_sizes(sizes, 2, 1, 8);
  EXPECT_EQ(mid.points, 3);
  EXPECT_EQ(mid.fit_lo, 2);
  EXPECT_EQ(mid.fit_hi, 8);
  EXPECT_NEAR(mid.D, 1.0, 1e-12);
  EXPECT_NE(describe_fit(mid).find("sizes 2..8"), std::string::npos) << describe_fit(mid);
  // The former default (sizes with N(>=L) >= 2) leaves out the lone largest stack, L = 16.
  const FractalFit two = fit_stack_sizes(sizes, 1, 2);
  EXPECT_EQ(two.fit_hi, 8);
  // Two points: a slope but no error.
  const FractalFit pair = fit_stack_sizes({1, 1, 3}, 1, 1);
  EXPECT_TRUE(pair.has_fit());
  EXPECT_NEAR(pair.D, 1.0, 1e-12);  // N(>=1) = 3, N(>=3) = 1
  EXPECT_TRUE(std::isnan(pair.D_stderr));
}

TEST(Analysis, StackGroupingMatchesBruteForceOnRandomGraphs) {
  std::mt19937 rng(7);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 60);
    const int m = static_cast<int>(rng() % (2 * n));
    std::vector<std::pair<int, int>> edges;
    for (int k = 0; k < m; ++k) edges.emplace_back(rng() % n, rng() % n);
    std::vector<int> sizes;
    const std::vector<int> id = group_components(n, edges, sizes);
    // Reference: breadth-first search from each node in order; components numbered by their smallest node.
    std::vector<std::vector<int>> adj(n);
    for (auto [a, b] : edges) {
      adj[a].push_back(b);
      adj[b].push_back(a);
    }
    std::vector<int> comp(n, -1), ref(n, -1), ref_sizes;
    int nc = 0;
    for (int i = 0; i < n; ++i) {
      if (comp[i] >= 0) continue;
      std::vector<int> members;
      std::queue<int> q;
      q.push(i);
      comp[i] = nc;
      while (!q.empty()) {
        const int x = q.front();
        q.pop();
        members.push_back(x);
        for (int y : adj[x])
          if (comp[y] < 0) { comp[y] = nc; q.push(y); }
      }
      ++nc;
      if (members.size() >= 2) {
        for (int x : members) ref[x] = static_cast<int>(ref_sizes.size());
        ref_sizes.push_back(static_cast<int>(members.size()));
      }
    }
    ASSERT_EQ(id, ref) << "trial " << trial;
    ASSERT_EQ(sizes, ref_sizes) << "trial " << trial;
  }
}

TEST(Analysis, FastContactSearchMatchesAllPairsInAPeriodicBox) {
  // Dense random platelets (overlaps allowed) in a small periodic box: the grid, the early rejects and the
  // minimum image must find exactly the contacts (and sphere-pair counts) of an all-pairs search.
  const auto& t = tmpl();
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  Box box;
  box.lo = {0, 0, 0};
  box.hi = {3.5, 3.5, 3.5};
  box.periodic[0] = box.periodic[1] = box.periodic[2] = true;
  PlateletState s;
  for (int k = 0; k < 16; ++k) {
    Vec3 axis{u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5};
    axis = (1.0 / norm(axis)) * axis;
    s.add({3.5 * u(rng), 3.5 * u(rng), 3.5 * u(rng)}, quat_from_axis_angle(axis, 2 * M_PI * u(rng)));
  }
  // Two platelets straddling the periodic boundary in x, 0.002 um apart face to face.
  s.add({0.01, 1.7, 1.7}, quat_from_axis_angle({0, 1, 0}, M_PI / 2));
  s.add({3.5 + 0.01 - 0.042, 1.7, 1.7}, quat_from_axis_angle({0, 1, 0}, M_PI / 2));
  AnalysisOptions o;
  const AnalysisResult r = analyze(t, o, s, {}, box);
  const int n = s.count();
  std::vector<std::vector<Vec3>> body(n);  // sphere offsets rotated into the world frame
  for (int a = 0; a < n; ++a)
    for (int i = 0; i < t.count(); ++i) body[a].push_back(rotate(s.quat[a], t.offsets_of_platelet(s.id[a])[i]));
  int found = 0;
  for (int a = 0; a < n; ++a)
    for (int b = a + 1; b < n; ++b) {
      Vec3 d = s.pos[b] - s.pos[a];
      d = {min_image(d.x, true, 3.5), min_image(d.y, true, 3.5), min_image(d.z, true, 3.5)};
      if (norm(d) > 2 * t.bounding_radius + o.cutoff) continue;  // no sphere pair can reach
      int pairs = 0, ff = 0;
      for (int i = 0; i < t.count(); ++i) {
        const Vec3 xa = body[a][i];
        for (int j = 0; j < t.count(); ++j) {
          const Vec3 xb = d + body[b][j];
          if (norm(xb - xa) - t.radius[i] - t.radius[j] < o.cutoff) {
            ++pairs;
            ff += t.kind[i] == kFace && t.kind[j] == kFace;
          }
        }
      }
      const PlateletContact* c = find(r, a, b);
      if (pairs == 0) {
        EXPECT_EQ(c, nullptr) << a << " " << b;
        continue;
      }
      ++found;
      ASSERT_NE(c, nullptr) << a << " " << b;
      EXPECT_EQ(c->pairs, pairs);
      EXPECT_EQ(c->ff, ff);
    }
  EXPECT_EQ(static_cast<int>(r.contacts.size()), found);
  const PlateletContact* across = find(r, n - 2, n - 1);
  ASSERT_NE(across, nullptr);
  EXPECT_EQ(across->cls, kContactFF);
  EXPECT_NEAR(across->ff_separation, 0.002, 1e-9);
  EXPECT_TRUE(across->cohesive);
  EXPECT_GE(found, 2);
}

TEST(Analysis, CaseSectionIsReadAndChecked) {
  const std::string base = demo_case_text();
  const Case c = read_case_string(base + "\n[analysis]\nenabled = true\nparallel_tolerance_deg = 3.5\n"
                                         "cohesive_separation = 0.0021\ninterval_rows = 4\n", "t.toml");
  EXPECT_TRUE(c.analysis.enabled);
  EXPECT_DOUBLE_EQ(c.analysis.parallel_tolerance_deg, 3.5);
  EXPECT_DOUBLE_EQ(c.analysis.cohesive_separation, 0.0021);
  EXPECT_EQ(c.analysis.interval_rows, 4);
  const AnalysisOptions o = analysis_options(c.analysis, c.law_shape.cutoff);
  EXPECT_DOUBLE_EQ(o.cutoff, c.law_shape.cutoff);
  EXPECT_FALSE(read_case_string(base, "t.toml").analysis.enabled);
  EXPECT_THROW(read_case_string(base + "\n[analysis]\ncohesive_separation = 2.0\n", "t.toml"), CaseError);
  EXPECT_THROW(read_case_string(base + "\n[analysis]\nenable = true\n", "t.toml"), CaseError);
}

TEST(Analysis, RunHookAppendsContactCountsPerClass) {
  Case c = read_case_string(std::string(demo_case_text()) + "\n[analysis]\nenabled = true\n", "t.toml");
  PlateletState s;
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add({0, 0, tmpl().thickness + 0.0018}, {1, 0, 0, 0});
  const std::string path = ::testing::TempDir() + "claydem_contacts_hook.csv";
  std::remove(path.c_str());
  append_contacts_row(path, c, tmpl(), s, {}, Box{}, 10, 0.5, 0);
  append_contacts_row(path, c, tmpl(), s, {}, Box{}, 20, 1.0, 0);
  std::ifstream in(path);
  std::string head, row1, row2, extra;
  std::getline(in, head);
  std::getline(in, row1);
  std::getline(in, row2);
  EXPECT_FALSE(std::getline(in, extra));
  EXPECT_EQ(head.rfind("step,time_us,stage,FF,EF,EE,FW,EW,", 0), 0u) << head;
  EXPECT_EQ(row1.rfind("10,0.5,0,1,0,0,0,0,1,0,1,1,0,1,", 0), 0u) << row1;
  EXPECT_EQ(row2.rfind("20,1,0,1,0,0,0,0,", 0), 0u) << row2;
  std::remove(path.c_str());
}

TEST(Analysis, FaceToFaceSeparationPaperAndMeanDefinitions) {
  const double tilt = 1.5 * M_PI / 180;
  const Quat qa{1, 0, 0, 0}, qb = quat_from_axis_angle({0, 1, 0}, tilt);
  const Vec3 d{0.4, 0.1, 0.043};
  const double th = tmpl().thickness;
  // By hand: a's mid-plane is z = 0, so b's centre is 0.043 from it; b's normal is (sin t, 0, cos t), so a's
  // centre is |d . n_b| = 0.4 sin t + 0.043 cos t from b's mid-plane.
  const double da = 0.043, db = 0.4 * std::sin(tilt) + 0.043 * std::cos(tilt);
  EXPECT_NEAR(ff_separation(d, qa, qb, th, FFSeparation::kPaper), std::min(da, db) - th, 1e-15);
  EXPECT_NEAR(ff_separation(d, qa, qb, th, FFSeparation::kMean), 0.5 * (da + db) - th, 1e-15);
  EXPECT_NEAR(ff_separation(d, qa, qb, th), std::min(da, db) - th, 1e-15);  // the paper's is the default
  for (auto how : {FFSeparation::kPaper, FFSeparation::kMean})
    EXPECT_NEAR(ff_separation(d, qa, qb, th, how), ff_separation(-d, qb, qa, th, how), 1e-15);
  // Parallel: both are exactly the COM-to-plane distance less the thickness.
  EXPECT_NEAR(ff_separation(d, qa, qa, th, FFSeparation::kPaper), 0.003, 1e-12);
  EXPECT_NEAR(ff_separation(d, qa, qa, th, FFSeparation::kMean), 0.003, 1e-12);
  // In a contact: b tilted 1.5 degrees, its centre 0.0015 um above a's mid-plane (less t) and 0.6 um to the
  // side, its overhanging part rising away from a (no overlap): cohesive by the paper's measure (the shorter
  // distance, 0.0015 um) and not by the mean (~0.009 um).
  PlateletState s;
  s.add({0, 0, 0}, qa);
  s.add({0.6, 0, th + 0.0015}, qb);
  AnalysisOptions paper, mean;
  mean.ff_separation = FFSeparation::kMean;
  const AnalysisResult rp = analyze(tmpl(), paper, s, {}, Box{}), rm = analyze(tmpl(), mean, s, {}, Box{});
  ASSERT_EQ(rp.contacts.size(), 1u);
  ASSERT_EQ(rm.contacts.size(), 1u);
  ASSERT_EQ(rp.contacts[0].cls, kContactFF);
  const Vec3 dd{0.6, 0, th + 0.0015};
  EXPECT_GT(rp.contacts[0].min_gap, 0.0);
  const double pa = std::fabs(dot(dd, body_normal(qa))), pb = std::fabs(dot(dd, body_normal(qb)));
  EXPECT_NEAR(rp.contacts[0].ff_separation, std::min(pa, pb) - th, 1e-15);
  EXPECT_NEAR(rm.contacts[0].ff_separation, 0.5 * (pa + pb) - th, 1e-15);
  EXPECT_EQ(rp.cohesive_ff, 1);
  EXPECT_EQ(rm.cohesive_ff, 0);
}

TEST(Analysis, FitAndSeparationKeysAreReadAndChecked) {
  const std::string base = demo_case_text();
  const Case c = read_case_string(base + "\n[analysis]\nff_separation = \"mean\"\nfit_min_size = 2\nfit_max_size = 9\n"
                                         "fit_min_count = 3\n", "t.toml");
  EXPECT_EQ(c.analysis.ff_separation, FFSeparation::kMean);
  const AnalysisOptions o = analysis_options(c.analysis, c.law_shape.cutoff);
  EXPECT_EQ(o.ff_separation, FFSeparation::kMean);
  EXPECT_EQ(o.fit_min_size, 2);
  EXPECT_EQ(o.fit_max_size, 9);
  EXPECT_EQ(o.fit_min_count, 3);
  const Case d = read_case_string(base, "t.toml");
  EXPECT_EQ(d.analysis.ff_separation, FFSeparation::kPaper);
  EXPECT_EQ(d.analysis.fit_min_count, 1);
  EXPECT_EQ(d.analysis.fit_max_size, 0);
  auto message = [&](const std::string& extra) {
    try {
      read_case_string(base + "\n[analysis]\n" + extra, "t.toml");
    } catch (const CaseError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  const std::string bad = message("ff_separation = \"shortest\"\n");
  EXPECT_NE(bad.find("analysis.ff_separation"), std::string::npos) << bad;
  EXPECT_NE(bad.find("paper"), std::string::npos) << bad;
  const std::string range = message("fit_min_size = 4\nfit_max_size = 3\n");
  EXPECT_NE(range.find("analysis.fit_max_size"), std::string::npos) << range;
}

// No fit: empty in the CSV, null in the JSON, "no fit" in the JSON's text; the definition is named.
TEST(Analysis, NoFitIsWrittenAsAbsent) {
  PlateletState s;
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add({5, 0, 0}, {1, 0, 0, 0});
  const AnalysisOptions o;
  const AnalysisResult r = analyze(tmpl(), o, s, {}, Box{});
  ASSERT_FALSE(r.fractal.has_fit());
  Snapshot snap;
  snap.state = s;
  snap.stage = "t";
  const std::string dir = ::testing::TempDir() + "claydem_nofit";
  WriteOptions w;
  w.spheres = false;
  write_analysis_files(dir, "s", snap, tmpl(), o, r, w);
  std::ifstream in(dir + "/s.json");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string j = ss.str();
  EXPECT_NE(j.find("\"D\": null"), std::string::npos) << j;
  EXPECT_NE(j.find("\"L_lo\": null"), std::string::npos) << j;
  EXPECT_NE(j.find("no fit"), std::string::npos) << j;
  EXPECT_NE(j.find("\"ff_separation\": \"paper\""), std::string::npos) << j;
  RunInputs ri;
  const auto cols = summary_columns();
  const auto row = summary_row("s", snap, r, ri);
  ASSERT_EQ(cols.size(), row.size());
  for (size_t k = 0; k < cols.size(); ++k)
    if (cols[k] == "fractal_D" || cols[k] == "fit_L_lo" || cols[k] == "fractal_D_stderr") EXPECT_EQ(row[k], "") << cols[k];
}
