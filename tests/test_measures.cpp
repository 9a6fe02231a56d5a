// The main outputs' formulas against a hand-built configuration: the void ratios (sediment and platens), the
// platen stresses, the radial stress sigma_h on the cylinder and K0 = sigma_h / mean(sigma_top, sigma_bottom),
// as written to series.csv by the run driver. The wall loads are recomputed here by brute force from the law
// (every sphere of every platelet against every wall, each platelet with its own template variant), the
// areas and volumes by hand: a regular hexagon of corner diameter d has area (3 sqrt 3 / 8) d^2.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#include "case.hpp"
#include "simulation.hpp"
#include "test_helpers.hpp"

namespace claydem::test {

Case experiment_case_from_text(const std::string& text, const std::string& name);  // test_experiment.cpp

namespace {

// Rows of series.csv as column name -> values.
std::map<std::string, std::vector<double>> read_series(const std::string& path) {
  std::ifstream in(path);
  std::map<std::string, std::vector<double>> cols;
  std::vector<std::string> names;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (names.empty()) {
      names = cells;
      continue;
    }
    for (size_t i = 0; i < cells.size() && i < names.size(); ++i) cols[names[i]].push_back(std::stod(cells[i]));
  }
  return cols;
}

// Law normal load of one wall (repulsion > 0), brute force over all spheres.
double wall_load(const PlateletTemplate& t, const LawTable& law, const PlateletState& s, const Wall& w) {
  double f = 0;
  for (int p = 0; p < s.count(); ++p) {
    const Mat3 R = rotation_matrix(s.quat[p]);
    const Vec3* off = t.offsets(template_variant(s.id[p], t.variants));
    for (int i = 0; i < t.count(); ++i) {
      Vec3 dir;
      const double sep = wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, s.pos[p] + R * off[i],
                                         t.radius[i], dir);
      if (sep < law.shape.cutoff) f += law_force(law.cls[wall_class(t.kind[i])], law.shape, sep);
    }
  }
  return f;
}

}  // namespace

TEST(Measures, VoidRatioStressesAndK0MatchTheHandComputation) {
  // Cylinder of diameter 2.4 um between platens 1.2 um apart. Platelet 0 flat, its face spheres 0.0013 um above
  // the bottom platen; platelet 1 flat, 0.0015 um below the top platen; platelet 2 upright in the x-z plane
  // (normal along y), its rim 0.0014 um inside the cylinder wall at mid height. No two platelets within the
  // cutoff of each other.
  const double H = 1.2, D = 2.4, t = 0.04, d = 1.0;
  const double half_sqrt2 = std::sqrt(0.5);
  double rim = 0;  // largest body-x reach of a sphere (edge spheres are shared by all variants)
  for (size_t i = 0; i < default_template().offset.size(); ++i)
    rim = std::max(rim, default_template().offset[i].x + default_template().radius[i % default_template().count()]);
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"measures\"\n[scene]\nsource = \"explicit\"\n"
    << "[[scene.platelet]]\npos = [0.0, 0.0, " << 0.5 * t + 0.0013 << "]\n"
    << "[[scene.platelet]]\npos = [0.0, 0.0, " << H - 0.5 * t - 0.0015 << "]\n"
    << "[[scene.platelet]]\npos = [" << std::setprecision(17) << 0.5 * D - rim - 0.0014 << ", 0.0, 0.6]\nquat = ["
    << half_sqrt2 << ", " << half_sqrt2 << ", 0.0, 0.0]\n"
    << "[scene.container]\ntype = \"cylinder\"\ndiameter = " << D << "\nheight = " << H << "\ntop_platen = true\n"
    << "[time]\ndt = 5e-5\n[fidelity]\nbarriers = false\n[checkpoint]\ninterval_seconds = 0\n"
    << "[output]\nhdf5 = false\nprogress_seconds = 1000\n"
    << "[[stages]]\ntype = \"settle\"\nname = \"one\"\nmax_time = 5e-5\ngravity = false\n";
  TempDir dir("measures");
  RunOptions opt;
  opt.backend = "cpu";
  opt.quiet = true;
  opt.threads = 1;
  opt.out_dir = dir.file("run");
  const Case c = experiment_case_from_text(o.str(), "measures.toml");
  Simulation sim(c, opt);
  ASSERT_EQ(sim.tmpl().offset.size(), default_template().offset.size());
  const PlateletState s0 = sim.scene().state;  // the row at the stage start is of this configuration
  const PlateletTemplate& tmpl = sim.tmpl();
  const LawTable law = make_law_table(c);
  sim.open_output();
  sim.run();
  const auto rows = read_series(dir.file("run/series.csv"));
  ASSERT_FALSE(rows.at("sigma_top_kPa").empty());

  const auto walls = make_container_walls(c.scene.container);
  double f_top = 0, f_bottom = 0, f_side = 0;
  for (const auto& w : walls) {
    const double f = wall_load(tmpl, law, s0, w);
    (w.name == "top" ? f_top : w.name == "bottom" ? f_bottom : f_side) = f;
  }
  // Each platelet is within the cutoff of exactly one wall, closer than the wall law's zero: every load is a
  // repulsion (K0 is reported only for a compressive mean vertical stress).
  ASSERT_GT(f_top, 0.0);
  ASSERT_GT(f_bottom, 0.0);
  ASSERT_GT(f_side, 0.0);
  ASSERT_NE(f_top, f_bottom);
  const double area = M_PI * 0.25 * D * D;                  // um^2, platen
  const double side = M_PI * D * H;                         // um^2, cylinder between the platens
  const double vp = 3.0 * std::sqrt(3.0) / 8.0 * d * d * t; // um^3, one platelet
  const double sig_top = f_top / area, sig_bottom = f_bottom / area, sig_h = f_side / side;
  const double k0 = sig_h / (0.5 * (sig_top + sig_bottom));
  const double e_platens = area * H / (3 * vp) - 1;
  const double sediment_top = H - 0.0015;                   // the top face of platelet 1
  const double e_sediment = area * sediment_top / (3 * vp) - 1;

  const double tol = 1e-9;
  EXPECT_NEAR(rows.at("sigma_top_kPa")[0], sig_top, tol * std::fabs(sig_top));
  EXPECT_NEAR(rows.at("sigma_bottom_kPa")[0], sig_bottom, tol * std::fabs(sig_bottom));
  EXPECT_NEAR(rows.at("sigma_h_kPa")[0], sig_h, tol * std::fabs(sig_h));
  EXPECT_NEAR(rows.at("K0")[0], k0, tol * std::fabs(k0));
  EXPECT_NEAR(rows.at("void_ratio_platens")[0], e_platens, 1e-12 * e_platens);
  EXPECT_NEAR(rows.at("void_ratio_sediment")[0], e_sediment, 1e-6 * e_sediment);
  // The public helpers agree with the same hand formulas.
  EXPECT_NEAR(sim.void_ratio(H), e_platens, 1e-12 * e_platens);
  EXPECT_NEAR(sim.platen_area(), area, 1e-12 * area);
}

}  // namespace claydem::test
