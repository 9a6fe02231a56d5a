// Extremes, part two (issue 13): the strongest attraction (paper case E: FF -200 nN) and the strongest repulsion
// (case F: FF barrier 50 nN) settle a pile of five platelets in a narrow cylinder, whose rims reach the side
// wall, and compress it to the top of case E's CI programme (1280 kPa), with the quick speed preset and the CI
// cases' time steps; a platelet standing against a flat side wall slides down it onto the bottom platen; an
// empty container is refused before anything is written.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <sstream>

#include "simulation.hpp"
#include "test_helpers.hpp"

using ::testing::AllOf;
using ::testing::HasSubstr;

namespace claydem::test {

Case experiment_case_from_text(const std::string& text, const std::string& name);  // test_experiment.cpp

namespace {

constexpr int kPile = 5;

RunOptions options(const std::string& dir) {
  RunOptions o;
  o.backend = "cpu";
  o.quiet = true;
  o.threads = 1;
  o.out_dir = dir;
  return o;
}

struct WallGap {
  double gap = INFINITY;
  std::string wall;
};

// The smallest sphere-wall separation over every platelet sphere (its own template variant) and wall.
WallGap smallest_wall_gap(const PlateletTemplate& t, const PlateletState& s, const std::vector<Wall>& walls) {
  WallGap best;
  for (int p = 0; p < s.count(); ++p) {
    const Mat3 R = rotation_matrix(s.quat[p]);
    const Vec3* off = t.offsets(template_variant(s.id[p], t.variants));
    for (const auto& w : walls)
      for (int i = 0; i < t.count(); ++i) {
        Vec3 dir;
        const double r = wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, s.pos[p] + R * off[i],
                                         t.radius[i], dir);
        if (r < best.gap) best = {r, w.name};
      }
  }
  return best;
}

// Five flat platelets piled in a 1.6 um cylinder: 0.004 um apart (inside the cutoff, so each is pulled into the
// well of the one below), twisted, and shifted sideways by up to 0.28 um, so that their rims come within
// 0.02 um of the side wall. The CI cases' speed options (preset "quick") and time step of the law; the settle
// stage shortened (2 us, checks every 0.1 us: the pile pulls itself together, not to the settle criterion) and
// dt_scale 3 (see the note at the tests), then the top of case E's CI programme, 1280 kPa, in one target
// (3 us at most: the servo brings the platen down from z = 0.6 um).
std::string pile_case(char law, double dt) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/" << law << ".toml\"]\n"
    << "[run]\nname = \"pile" << law << "\"\n[scene]\nsource = \"explicit\"\n";
  const double t = 0.04, gap = 0.004;
  for (int k = 0; k < kPile; ++k) {
    const double a = 0.5 * 0.7 * k, shift = 0.28 * ((k % 4) - 1.5) / 1.5;
    const double phi = 2.1 * k;
    o << "[[scene.platelet]]\npos = [" << shift * std::cos(phi) << ", " << shift * std::sin(phi) << ", "
      << 0.5 * t + 0.006 + k * (t + gap) << "]\nquat = [" << std::cos(a) << ", 0.0, 0.0, " << std::sin(a) << "]\n";
  }
  o << "[scene.container]\ntype = \"cylinder\"\ndiameter = 1.6\nheight = 0.6\n"
    << "[physics]\ngravity = 1e-5\n[speed]\npreset = \"quick\"\n[time]\ndt = " << dt << "\n"
    << "[checkpoint]\ninterval_seconds = 0\n"
    << "[output]\nseries_interval = 0.5\nprogress_seconds = 1000\nhdf5 = false\n"
    << R"([[stages]]
type = "settle"
name = "settle"
max_time = 2.0
min_time = 0.5
check_interval = 0.1
dt_scale = 3.0

[[stages]]
type = "compress"
name = "load"
targets = [1280.0]
max_time = 3.0
check_interval = 0.1
approach_gap = 0.02
servo = { alpha = 0.5, band = 0.5, interval = 20 }
)";
  return o.str();
}

void settle_and_compress(char law, double dt) {
  SCOPED_TRACE(std::string("law ") + law);
  TempDir dir(std::string("pile") + law);
  Simulation sim(experiment_case_from_text(pile_case(law, dt), std::string("pile") + law + ".toml"),
                 options(dir.file("run")));
  sim.open_output();
  sim.run();  // a guard trip (DivergenceError) fails the test
  ASSERT_TRUE(sim.finished());
  ASSERT_EQ(sim.results().size(), 2u);  // the settle and the target
  const auto& settle = sim.results()[0];
  double e_prev = settle.void_ratio;
  for (size_t k = 1; k < sim.results().size(); ++k) {
    const auto& r = sim.results()[k];
    EXPECT_TRUE(r.criterion_met) << r.name;
    EXPECT_NEAR(r.sigma_top, r.target, 0.05 * r.target) << r.name;
    EXPECT_LT(r.void_ratio, e_prev) << r.name << ": the void ratio must fall with every target";
    EXPECT_GT(r.void_ratio, 0.0) << r.name;
    e_prev = r.void_ratio;
  }
  PlateletState s;
  sim.backend().download(s);
  const LawShape& shape = sim.config().law_shape;
  for (int p = 0; p < s.count(); ++p)
    EXPECT_TRUE(std::isfinite(s.pos[p].x) && std::isfinite(s.pos[p].y) && std::isfinite(s.pos[p].z)) << p;
  // No overlap between platelets or with any wall (below r_min the force is clamped), and the pile is pressed:
  // some sphere pair is inside the FF well (closer than 0.0025 um) and some rim is within the cutoff of the side
  // wall or a platen.
  EXPECT_TRUE(platelet_pairs_closer_than(sim.tmpl(), s, sim.scene().box, shape.r_min).empty());
  EXPECT_FALSE(platelet_pairs_closer_than(sim.tmpl(), s, sim.scene().box, 0.0025).empty());
  const WallGap g = smallest_wall_gap(sim.tmpl(), s, sim.backend().walls());
  EXPECT_GT(g.gap, shape.r_min) << g.wall;
  EXPECT_LT(g.gap, shape.cutoff) << g.wall;
  std::cout << "[extreme law " << law << "] settle " << settle.sim_time << " us (criterion "
            << settle.criterion_met << "), e " << settle.void_ratio << "; targets (sigma kPa, e, met):";
  for (size_t k = 1; k < sim.results().size(); ++k)
    std::cout << " " << sim.results()[k].sigma_top << ", " << sim.results()[k].void_ratio << ", "
              << sim.results()[k].criterion_met << ";";
  std::cout << "; closest wall " << g.wall << " " << g.gap << " um\n";
}

}  // namespace

// The quick preset's settling step (dt_scale 8) is 2.1x the critical step of a platelet on six FF contacts of
// law E (claydem's own estimate; measured: `claydem run cases/ci/E.toml --set scene.container.height=1.0`
// stops at step 108700 with the energy-growth guard); these tests settle with dt_scale 3.
TEST(ExtremeLaws, StrongestAttractionESettlesAndCompressesTo1280kPa) { settle_and_compress('E', 1.15e-5); }

TEST(ExtremeLaws, StrongestRepulsionFSettlesAndCompressesTo1280kPa) { settle_and_compress('F', 1.4e-5); }

// A platelet standing on its rim, its face 0.003 um from the x = +0.7 wall of a box container, released under
// the CI gravity: the face-wall attraction holds it against the wall while it slides down onto the bottom
// platen; it ends resting there, against both walls, overlapping neither.
TEST(Extremes, PlateletStandingAgainstASideWallSlidesDownItOntoThePlaten) {
  const double half_t = 0.02, face_gap = 0.003;
  // Rotated 90 degrees about y: the body normal (z) points along world x.
  const double c = std::cos(0.25 * M_PI);
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"wall\"\n[scene]\nsource = \"explicit\"\n[[scene.platelet]]\npos = ["
    << 0.7 - half_t - face_gap << ", 0.0, 0.56]\nquat = [" << c << ", 0.0, " << c << ", 0.0]\n"
    << R"([scene.container]
type = "box"
width = 1.4
height = 1.2
[physics]
gravity = 1e-5
[speed]
preset = "quick"
[time]
dt = 5e-5
[checkpoint]
interval_seconds = 0
[output]
series_interval = 1.0
progress_seconds = 1000
hdf5 = false
[[stages]]
type = "settle"
name = "settle"
max_time = 40.0
min_time = 1.0
check_interval = 0.5
)";
  TempDir dir("sidewall");
  Case cs = experiment_case_from_text(o.str(), "sidewall.toml");
  Simulation sim(cs, options(dir.file("run")));
  // The start: the face, not the rim, is next to the side wall (sphere centre offsets from the body are
  // radius 0.02, so the face spheres' surfaces sit at the wall gap): some sphere within the cutoff of it.
  PlateletState s0;
  sim.backend().download(s0);
  const WallGap g0 = smallest_wall_gap(sim.tmpl(), s0, sim.backend().walls());
  ASSERT_LT(g0.gap, sim.config().law_shape.cutoff) << g0.wall;
  sim.open_output();
  sim.run();
  ASSERT_TRUE(sim.finished());
  EXPECT_TRUE(sim.results().at(0).criterion_met);
  PlateletState s;
  sim.backend().download(s);
  const double r_min = sim.config().law_shape.r_min, cutoff = sim.config().law_shape.cutoff;
  // Still upright against the side wall (normal along x) and down on the platen (centre at ~ its radius).
  const Vec3 normal = rotate(s.quat[0], Vec3{0, 0, 1});
  EXPECT_GT(std::fabs(normal.x), 0.99);
  EXPECT_LT(s.pos[0].z, 0.52);
  EXPECT_GT(s.pos[0].z, 0.4);
  // Each wall it rests on is within the cutoff of some sphere and none overlaps.
  for (const auto& w : sim.backend().walls()) {
    const WallGap g = smallest_wall_gap(sim.tmpl(), s, {w});
    EXPECT_GT(g.gap, r_min) << w.name;
    if (w.name == "bottom" || w.normal.x < -0.5) EXPECT_LT(g.gap, cutoff) << w.name << " at " << g.gap;
  }
}

// An empty container: every way of asking for one is refused with the key named, before the run directory is
// created. A run with no platelets has no void ratio, no stress and nothing to settle: a user asking for one has
// made a mistake (a solid fraction too small for the container, a poses file with only its header).
TEST(Extremes, EmptyContainerIsRefusedBeforeAnythingIsWritten) {
  TempDir dir("empty");
  const std::string head = std::string("include = [\"") + CLAYDEM_SOURCE_DIR + "/cases/paper/laws/B.toml\"]\n" +
                           "[scene.container]\ntype = \"cylinder\"\ndiameter = 2.4\nheight = 3.0\n";
  write_text(dir.file("header_only.csv"), "# claydem platelet poses; units um\nid,x,y,z,qw,qx,qy,qz\n");
  const struct {
    const char* what;
    std::string scene;
    const char* message;
  } cases[] = {
      {"solid fraction rounding to no platelet", "[scene]\nsource = \"random\"\nsolid_fraction = 1e-4\n",
       "scene.solid_fraction gives no platelets"},
      {"neither count nor fraction", "[scene]\nsource = \"random\"\nplatelets = 0\n", "scene.platelets"},
      {"explicit scene without entries", "[scene]\nsource = \"explicit\"\n", "needs [[scene.platelet]] entries"},
      {"poses file with only its header",
       "[scene]\nsource = \"file\"\nposes_file = \"" + dir.file("header_only.csv") + "\"\n", "no platelets"},
  };
  for (const auto& k : cases) {
    const std::string file = dir.file("empty.toml"), out = dir.file("run");
    write_text(file, head + k.scene + "[[stages]]\ntype = \"settle\"\nname = \"s\"\nmax_time = 1.0\n");
    const int status = std::system((std::string("'") + CLAYDEM_BINARY + "' run '" + file + "' --out '" + out +
                                    "' --threads 1 --backend cpu > '" + dir.file("log") + "' 2>&1")
                                       .c_str());
    const std::string log = read_text(dir.file("log"));
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 2) << k.what << ": " << log;
    EXPECT_THAT(log, AllOf(HasSubstr("claydem: error"), HasSubstr(k.message))) << k.what;
    EXPECT_FALSE(std::filesystem::exists(out)) << k.what << ": nothing is written";
  }
}

}  // namespace claydem::test
