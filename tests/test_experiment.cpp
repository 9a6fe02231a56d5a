// The experiment (issue 4): generation to a solid fraction, stages in order each ending by its criterion,
// bad stage definitions. The servo is tested in test_servo.cpp, checkpoints and resume in test_checkpoint.cpp.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <sstream>

#include "case.hpp"
#include "case_reader.hpp"
#include "scene.hpp"
#include "simulation.hpp"
#include "stages/fidelity.hpp"
#include "stages/stage_config.hpp"
#include "test_helpers.hpp"

using ::testing::AllOf;
using ::testing::HasSubstr;

namespace claydem::test {

// A small elastic sample: three parallel platelets stacked at the FF equilibrium on the bottom platen of a
// 1.3 um cylinder (no side-wall contact), law of case B, no gravity. `stages` is appended as written.
std::string experiment_stack_case(const std::string& stages, const std::string& extra) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"stack\"\n"
    << "[scene]\nsource = \"explicit\"\n";
  const double t = 0.04, s = 0.002;
  const double twist[3] = {0.0, 0.61, 1.37};
  for (int k = 0; k < 3; ++k) {
    const double z = 0.5 * t + s + k * (t + s);
    const double a = 0.5 * twist[k];
    o << "[[scene.platelet]]\npos = [" << 0.001 * k << ", 0.0, " << z << "]\nquat = [" << std::cos(a) << ", 0.0, 0.0, "
      << std::sin(a) << "]\nvel = [0.0, 0.0, " << (k == 2 ? -0.003 : 0.0) << "]\n";
  }
  o << "[scene.container]\ntype = \"cylinder\"\ndiameter = 1.3\nheight = 0.3\n"
    << "[speed]\ngravity_factor = 0.0\n"
    << "[time]\ndt = 5e-5\n"
    << "[checkpoint]\ninterval_seconds = 0\n"
    << "[fidelity]\nbarriers = false\n"
    << "[output]\nseries_interval = 0.05\nprogress_seconds = 1000\nhdf5 = false\n"
    << extra << "\n"
    << stages;
  return o.str();
}

const char* kStackStages = R"(
[[stages]]
type = "settle"
name = "rest"
max_time = 2.0
check_interval = 0.02
scale_factor = 0.5
scale_interval = 0.01
ke_per_platelet = 1e-6
max_speed = 5e-3
window = 2

[[stages]]
type = "compress"
name = "load"
targets = [10.0, 20.0]
max_time = 3.0
check_interval = 0.01
local_damping = 0.2
tolerance = 0.05
unbalanced = 0.05
consecutive = 3
approach_gap = 0.01
servo = { alpha = 0.5, speed_fraction = 0.1, interval = 20 }

[[stages]]
type = "compress"
name = "unload"
targets = [5.0]
max_time = 3.0
check_interval = 0.01
local_damping = 0.2
tolerance = 0.05
unbalanced = 0.05
consecutive = 3
servo = { alpha = 0.5, speed_fraction = 0.1, interval = 20 }
)";

// Case text with includes: read through a file (includes are resolved by read_case_file).
Case experiment_case_from_text(const std::string& text, const std::string& name) {
  static TempDir dir("experiment_cases");
  write_text(dir.file(name), text);
  return read_case_file(dir.file(name));
}

namespace {

std::string error_of(const std::string& text) {
  try {
    experiment_case_from_text(text, "bad.toml");
  } catch (const CaseError& e) {
    return e.what();
  }
  return "(no error)";
}

std::string cylinder_case(double diameter, double height, const std::string& count) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nseed = 5\n[scene]\nsource = \"random\"\n" << count << "\nmin_separation = 0.02\n"
    << "[scene.container]\ntype = \"cylinder\"\ndiameter = " << diameter << "\nheight = " << height << "\n";
  return o.str();
}

}  // namespace

TEST(Experiment, GenerationHitsTheSolidFractionWithoutOverlap) {
  // The CI-size container at the paper's solid fraction 0.06.
  Case c = experiment_case_from_text(cylinder_case(2.4, 3.0, "solid_fraction = 0.06"), "gen.toml");
  const PlateletTemplate t = make_template(c);
  const Scene sc = build_scene(c, t);
  const double vp = hexagon_prism_volume(c.platelet.diameter, c.platelet.thickness);
  const int want = static_cast<int>(std::lround(0.06 * scene_volume(c.scene) / vp));
  EXPECT_EQ(sc.state.count(), want);
  EXPECT_EQ(sc.requested, want);
  EXPECT_NEAR(sc.solid_fraction, 0.06, 0.5 * vp / scene_volume(c.scene) + 1e-12);
  EXPECT_THAT(sc.summary, HasSubstr("solid fraction"));
  // No sphere pair of different platelets closer than min_separation, no sphere closer than it to a wall.
  EXPECT_GE(min_separation_of_state(t, sc.state, sc.box), c.scene.min_separation);
  for (int p = 0; p < sc.state.count(); ++p) {
    const Mat3 R = rotation_matrix(sc.state.quat[p]);
    for (const Wall& w : sc.walls)
      for (int i = 0; i < t.count(); ++i) {
        Vec3 dir;
        const double r = wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius,
                                         sc.state.pos[p] + R * t.offset[i], t.radius[i], dir);
        ASSERT_GE(r, c.scene.min_separation) << "platelet " << p << " sphere " << i << " wall " << w.name;
      }
  }
}

TEST(Experiment, GenerationFailsClearlyWhenTheTargetCannotBeReached) {
  // A container that holds a few platelets at most.
  try {
    Case c = experiment_case_from_text(cylinder_case(1.2, 1.2, "platelets = 12"), "full.toml");
    build_scene(c, make_template(c));
    FAIL() << "expected a SceneError";
  } catch (const SceneError& e) {
    EXPECT_THAT(std::string(e.what()), AllOf(HasSubstr("placed only"), HasSubstr("of 12"), HasSubstr("solid fraction"),
                                             HasSubstr("lower scene.solid_fraction")));
  }
  try {
    Case c = experiment_case_from_text(cylinder_case(0.9, 3.0, "platelets = 2"), "tiny.toml");
    build_scene(c, make_template(c));
    FAIL() << "expected a SceneError";
  } catch (const SceneError& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("too small for one platelet"));
  }
}

// Columns of stacks closer than a platelet's span overlap at some rotation about the normal (each column is turned
// at random): the stacks scene once floored the pitch below that span, and the first step of such a scene blew up
// (found by bench/bench_energy_drift at gap 0.05 um, solid fraction 0.3). Now refused, naming the key and the limit;
// the largest fraction it names is accepted and every pair of platelets is then at least a span apart.
TEST(Experiment, StacksThatWouldOverlapAreRefused) {
  const std::string head = "[run]\nname = \"stacks\"\n" + std::string(kSmallCaseLaw) +
                           "[scene]\nsource = \"stacks\"\nplatelets = 12\nstack_height = 3\nstack_gap = 0.05\n";
  std::string limit;
  try {
    Case c = read_case_string(head + "solid_fraction = 0.3\n", "stacks.toml");
    build_scene(c, make_template(c));
    FAIL() << "expected a SceneError";
  } catch (const SceneError& e) {
    const std::string m = e.what();
    EXPECT_THAT(m, AllOf(HasSubstr("stacks.toml"), HasSubstr("scene.solid_fraction = 0.3"), HasSubstr("overlap"),
                         HasSubstr("allowed: solid_fraction <=")));
    limit = m.substr(m.find("<= ") + 3);
    limit = limit.substr(0, limit.find(' '));
  }
  ASSERT_FALSE(limit.empty());
  const double fmax = std::stod(limit) * (1 - 1e-3);  // the printed limit, rounded down a little
  Case c = read_case_string(head + "solid_fraction = " + std::to_string(fmax) + "\n", "stacks.toml");
  const PlateletTemplate t = make_template(c);
  const Scene sc = build_scene(c, t);
  ASSERT_EQ(sc.state.count(), 12);
  for (int a = 0; a < 12; ++a)
    for (int b = a + 1; b < 12; ++b) {
      Vec3 d = sc.state.pos[b] - sc.state.pos[a];
      d.x -= (sc.box.hi.x - sc.box.lo.x) * std::round(d.x / (sc.box.hi.x - sc.box.lo.x));
      d.y -= (sc.box.hi.y - sc.box.lo.y) * std::round(d.y / (sc.box.hi.y - sc.box.lo.y));
      if (std::fabs(d.z) < t.thickness) EXPECT_GE(std::hypot(d.x, d.y), 2 * t.bounding_radius) << a << " " << b;
    }
}

TEST(Experiment, StagesRunInOrderAndEachEndsByItsCriterion) {
  Case c = experiment_case_from_text(experiment_stack_case(kStackStages, ""), "stack.toml");
  ASSERT_EQ(c.stages.size(), 3u);
  EXPECT_EQ(c.stages[1].programme, (std::vector<double>{10.0, 20.0}));
  RunOptions o;
  o.backend = "cpu";
  o.quiet = true;
  o.write_outputs = false;
  o.threads = 2;
  Simulation sim(std::move(c), o);
  sim.run();
  EXPECT_TRUE(sim.finished());
  EXPECT_FALSE(sim.stopped());
  const auto& r = sim.results();
  ASSERT_EQ(r.size(), 4u);
  const char* names[4] = {"rest", "load@10kPa", "load@20kPa", "unload@5kPa"};
  long long steps = 0;
  for (size_t i = 0; i < r.size(); ++i) {
    EXPECT_EQ(r[i].name, names[i]);
    EXPECT_TRUE(r[i].criterion_met) << r[i].name << " ended at its max_time";
    EXPECT_GT(r[i].steps, 0);
    EXPECT_GE(r[i].wall_seconds, 0.0);
    steps += r[i].steps;
    if (r[i].type == "compress") EXPECT_NEAR(r[i].sigma_top, r[i].target, 0.05 * r[i].target + 1e-9) << r[i].name;
  }
  EXPECT_EQ(steps, sim.step());
  // Each compression target was reached by moving the platen: loading lowers it, unloading raises it.
  EXPECT_LT(r[2].void_ratio, r[1].void_ratio);
  EXPECT_GT(r[3].void_ratio, r[2].void_ratio);
}

TEST(Experiment, BadStageDefinitionsGetClearErrors) {
  const std::string base = experiment_stack_case("", "");
  auto stage = [&](const std::string& body) { return base + "\n[[stages]]\n" + body; };
  EXPECT_THAT(error_of(stage("type = \"compress\"\nmax_time = 1.0\n")),
              AllOf(HasSubstr("bad.toml"), HasSubstr("[[stages]] #1"), HasSubstr("targets"), HasSubstr("sigma_start")));
  EXPECT_THAT(error_of(stage("type = \"compress\"\nmax_time = 1.0\ntargets = [1.0]\nsigma_start = 1.0\nsigma_end = 2.0\n")),
              AllOf(HasSubstr("[[stages]] #1"), HasSubstr("not both")));
  EXPECT_THAT(error_of(stage("type = \"compress\"\nmax_time = 1.0\nsigma_start = 0.1\nsigma_end = 12.8\nratio = 0.5\n")),
              AllOf(HasSubstr("ratio"), HasSubstr("loading needs ratio > 1")));
  EXPECT_THAT(error_of(stage("type = \"compress\"\nmax_time = 1.0\nsigma_start = 0.1\nsigma_end = 12.8\nratio = 1.0\n")),
              HasSubstr("ratio"));
  EXPECT_THAT(error_of(stage("type = \"compress\"\nmax_time = 1.0\ntargets = [1.0, 1.0]\n")),
              AllOf(HasSubstr("targets[1]"), HasSubstr("repeats")));
  EXPECT_THAT(error_of(stage("type = \"compress\"\nmax_time = 1.0\ntargets = [-1.0]\n")),
              AllOf(HasSubstr("targets[0]"), HasSubstr("kPa")));
  EXPECT_THAT(error_of(stage("type = \"compress\"\nname = \"load\"\nmax_time = 1.0\ntargets = [1.0]\ntolerance = 2.0\n")),
              AllOf(HasSubstr("\"load\""), HasSubstr("tolerance"), HasSubstr("outside")));
  EXPECT_THAT(error_of(stage("type = \"compress\"\nmax_time = 1.0\ntargets = [1.0]\nservo = { gain = 3.0 }\n")),
              AllOf(HasSubstr("[[stages]] #1"), HasSubstr("servo.gain")));
  EXPECT_THAT(error_of(stage("type = \"compress\"\nmax_time = 1.0\ntargets = [1.0]\nscale_factor = 0.9\n")),
              HasSubstr("scale_factor"));  // a settle key is unknown in a compress stage
  EXPECT_THAT(error_of(stage("type = \"settle\"\nmax_time = 1.0\ndt_scale = 0.0\n")), HasSubstr("dt_scale"));
  // A compress stage without a top platen is refused before anything runs.
  std::string no_top = stage("type = \"compress\"\nmax_time = 1.0\ntargets = [1.0]\n");
  no_top.replace(no_top.find("height = 0.3"), 12, "height = 0.3\ntop_platen = false");
  RunOptions o;
  o.backend = "cpu";
  o.quiet = true;
  o.write_outputs = false;
  try {
    Simulation sim(experiment_case_from_text(no_top, "bad.toml"), o);
    FAIL() << "expected a CaseError";
  } catch (const CaseError& e) {
    EXPECT_THAT(std::string(e.what()), AllOf(HasSubstr("[[stages]] #1"), HasSubstr("top platen")));
  }
}

TEST(Experiment, LoadingProgrammes) {
  EXPECT_EQ(geometric_programme(0.1, 12.8, 2.0).size(), 8u);
  EXPECT_NEAR(geometric_programme(0.1, 12.8, 2.0).back(), 12.8, 1e-9);
  const auto un = geometric_programme(12.8, 1.0, 0.5);  // 12.8 6.4 3.2 1.6, then 1 exactly
  ASSERT_EQ(un.size(), 5u);
  EXPECT_EQ(un.back(), 1.0);
  EXPECT_NEAR(un[3], 1.6, 1e-12);
}

TEST(Experiment, LawBarriersOfCasesAAndB) {
  for (const char* id : {"A", "B"}) {
    Case c = experiment_case_from_text(std::string("include = [\"") + CLAYDEM_SOURCE_DIR + "/cases/paper/laws/" + id +
                                           ".toml\"]\n[scene]\nsource = \"explicit\"\n[[scene.platelet]]\npos = [0.0, 0.0, 0.0]\n",
                                       std::string("law_") + id + ".toml");
    const LawBarriers b = law_barriers(make_template(c), make_law_table(c));
    ASSERT_EQ(b.classes.size(), 3u);
    // FF: the calibrated hump (F_R = 1 nN) is a barrier in both; EF has one only in A (alkaline).
    EXPECT_TRUE(b.classes[0].has_barrier) << id;
    EXPECT_NEAR(b.classes[0].well_force, -10.0, 1.0) << id;
    EXPECT_NEAR(b.classes[0].peak_force, 1.0, 0.15) << id;
    EXPECT_EQ(b.classes[1].has_barrier, std::string(id) == "A") << id;
    EXPECT_GE(b.smallest, 0);
    EXPECT_LT(b.smallest_energy(), b.classes[0].energy);
    EXPECT_THAT(b.describe(), HasSubstr(std::string(id) == "A" ? "EF: barrier" : "EF: no long-range barrier"));
  }
}

}  // namespace claydem::test
