// Runs at the extremes (issue 13): a single platelet settling against the bottom platen, a three-platelet
// stack compressed to 10 MPa (~800 x the paper's largest target): with a step that resolves the stiffened
// contacts it reaches every target with no overlap and the void ratio falling; with the CI step the guards
// stop it, name the platelets and the load as the likely cause, and keep the last good checkpoint.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <sstream>

#include "checkpoint.hpp"
#include "simulation.hpp"
#include "stages/guards.hpp"
#include "test_helpers.hpp"

using ::testing::AllOf;
using ::testing::HasSubstr;

namespace claydem::test {

Case experiment_case_from_text(const std::string& text, const std::string& name);  // test_experiment.cpp

namespace {

// Three twisted platelets stacked at the FF equilibrium on the bottom platen of a 1.3 um cylinder (as in
// test_experiment.cpp), no gravity, loaded by the servo to 10, 100, 1000 and 10000 kPa.
std::string stack_10mpa_case(double dt) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"stack10MPa\"\n[scene]\nsource = \"explicit\"\n";
  const double t = 0.04, s = 0.002, twist[3] = {0.0, 0.61, 1.37};
  for (int k = 0; k < 3; ++k)
    o << "[[scene.platelet]]\npos = [" << 0.001 * k << ", 0.0, " << 0.5 * t + s + k * (t + s) << "]\nquat = ["
      << std::cos(0.5 * twist[k]) << ", 0.0, 0.0, " << std::sin(0.5 * twist[k]) << "]\n";
  o << "[scene.container]\ntype = \"cylinder\"\ndiameter = 1.3\nheight = 0.3\n[speed]\ngravity_factor = 0.0\n"
    << "[time]\ndt = " << dt << "\n[checkpoint]\ninterval_seconds = 0\n[fidelity]\nbarriers = false\n"
    << "[output]\nseries_interval = 0.01\nprogress_seconds = 1000\nhdf5 = false\n"
    << R"([[stages]]
type = "compress"
name = "load"
targets = [10.0, 100.0, 1000.0, 10000.0]
max_time = 0.5
check_interval = 0.01
local_damping = 0.2
tolerance = 0.05
unbalanced = 0.05
consecutive = 3
approach_gap = 0.01
servo = { alpha = 0.5, speed_fraction = 0.1, interval = 20 }
)";
  return o.str();
}

RunOptions options(const std::string& dir) {
  RunOptions o;
  o.backend = "cpu";
  o.quiet = true;
  o.threads = 1;
  o.out_dir = dir;
  return o;
}

double smallest_wall_gap(const PlateletTemplate& t, const PlateletState& s, const std::vector<Wall>& walls) {
  double best = INFINITY;
  for (int p = 0; p < s.count(); ++p) {
    const Mat3 R = rotation_matrix(s.quat[p]);
    const Vec3* off = t.offsets(template_variant(s.id[p], t.variants));
    for (const auto& w : walls)
      for (int i = 0; i < t.count(); ++i) {
        Vec3 dir;
        best = std::min(best, wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, s.pos[p] + R * off[i],
                                              t.radius[i], dir));
      }
  }
  return best;
}

}  // namespace

TEST(Extremes, TenMegapascalOnAStackHoldsWithAStepThatResolvesIt) {
  TempDir dir("tenmpa");
  Simulation sim(experiment_case_from_text(stack_10mpa_case(1e-5), "tenmpa.toml"), options(dir.file("run")));
  sim.open_output();
  sim.run();  // a guard trip would throw
  ASSERT_TRUE(sim.finished());
  ASSERT_EQ(sim.results().size(), 4u);
  double e_prev = INFINITY;
  for (const auto& r : sim.results()) {
    EXPECT_TRUE(r.criterion_met) << r.name;
    EXPECT_NEAR(r.sigma_top, r.target, 0.05 * r.target) << r.name;
    EXPECT_LT(r.void_ratio, e_prev) << r.name << ": the void ratio must fall with every target";
    e_prev = r.void_ratio;
  }
  PlateletState s;
  sim.backend().download(s);
  const LawShape& law = sim.config().law_shape;
  for (const auto& p : s.pos) EXPECT_TRUE(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
  // No overlap: no sphere pair of two platelets, nor a sphere and a wall, closer than the law's clamp.
  EXPECT_TRUE(platelet_pairs_closer_than(sim.tmpl(), s, sim.scene().box, law.r_min).empty());
  EXPECT_GT(smallest_wall_gap(sim.tmpl(), s, sim.backend().walls()), law.r_min);
  // ... and the platelets are pressed together: some pair closer than the FF equilibrium (~0.002 um).
  EXPECT_FALSE(platelet_pairs_closer_than(sim.tmpl(), s, sim.scene().box, 0.0018).empty());
}

TEST(Extremes, TenMegapascalWithTheCIStepIsStoppedWithTheLoadAsCause) {
  TempDir dir("tenmpa_fast");
  const std::string out = dir.file("run");
  Simulation sim(experiment_case_from_text(stack_10mpa_case(5e-5), "tenmpa_fast.toml"), options(out));
  sim.open_output();
  try {
    sim.run();
    FAIL() << "expected the guards to stop the run";
  } catch (const DivergenceError& e) {
    EXPECT_THAT(std::string(e.what()),
                AllOf(HasSubstr("[load] step"), HasSubstr("likely cause: time step too large for this load"),
                      HasSubstr("1e+04 kPa"), HasSubstr("is the last good one")));
    EXPECT_EQ(e.platelet_ids(), (std::vector<int>{0, 1, 2}));
    const Checkpoint c = read_checkpoint(out + "/checkpoint.bin");
    EXPECT_LT(c.progress.step, e.step());
    EXPECT_EQ(c.progress.target, 3);  // written at the end of the 1000 kPa target, before the bad one
    for (const auto& p : c.state.pos) EXPECT_TRUE(std::isfinite(p.z) && p.z > 0 && p.z < 0.3);
  }
}

TEST(Extremes, SinglePlateletSettlesOntoTheBottomPlaten) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << R"([run]
name = "one"
[scene]
source = "explicit"
[[scene.platelet]]
pos = [0.05, 0.0, 0.2]
quat = [0.9950041652780258, 0.09983341664682815, 0.0, 0.0]
[scene.container]
type = "cylinder"
diameter = 1.3
height = 0.5
[speed]
gravity_factor = 4000.0
[time]
dt = 5e-5
[checkpoint]
interval_seconds = 0
[fidelity]
barriers = false
[output]
series_interval = 1.0
progress_seconds = 1000
hdf5 = false
[[stages]]
type = "settle"
name = "settle"
max_time = 40.0
check_interval = 0.5
scale_factor = 0.95
scale_interval = 0.04
dt_scale = 8.0
ke_per_platelet = 2e-7
max_speed = 3e-3
window = 3
)";
  TempDir dir("one");
  Simulation sim(experiment_case_from_text(o.str(), "one.toml"), options(dir.file("run")));
  sim.open_output();
  sim.run();
  ASSERT_TRUE(sim.finished());
  EXPECT_TRUE(sim.results().at(0).criterion_met);
  PlateletState s;
  sim.backend().download(s);
  // Resting on the platen: in contact (within the cutoff) and not overlapping it.
  const double gap = smallest_wall_gap(sim.tmpl(), s, sim.backend().walls());
  EXPECT_GT(gap, sim.config().law_shape.r_min);
  EXPECT_LT(gap, sim.config().law_shape.cutoff);
  EXPECT_LT(s.pos[0].z, 0.1);
}

}  // namespace claydem::test
