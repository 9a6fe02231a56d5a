// "Settled" means a settled sediment (issue 11): mechanical equilibrium, every platelet supported, and not
// before gravity could have moved a platelet; speed presets and the validated ranges of the speed options.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "analysis/analysis.hpp"
#include "case.hpp"
#include "case_reader.hpp"
#include "scene.hpp"
#include "simulation.hpp"
#include "stages/presets.hpp"
#include "stages/settle_criterion.hpp"
#include "test_helpers.hpp"

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

namespace claydem::test {

std::string experiment_stack_case(const std::string& stages, const std::string& extra);  // test_experiment.cpp
Case experiment_case_from_text(const std::string& text, const std::string& name);

namespace {

// Brute force: dv/dt = g - c v, dz/dt = v, integrated with a small step until z reaches d.
double brute_fall_time(double d, double g, double c) {
  const double h = 1e-5 * std::sqrt(2 * d / g);
  double z = 0, v = 0, t = 0;
  while (z < d) {
    // Midpoint (second order) step.
    const double vm = v + 0.5 * h * (g - c * v);
    z += h * vm;
    v += h * (g - c * vm);
    t += h;
  }
  return t;
}

}  // namespace

TEST(SettleCriterion, FallTimeMatchesAStepByStepFall) {
  // Free fall: sqrt(2 d / g) exactly.
  EXPECT_NEAR(fall_time(0.76, 1e-5, 0.0), std::sqrt(2 * 0.76 / 1e-5), 1e-9 * 390);
  // Weak, moderate and strong drag against a step-by-step integration (strong: terminal-speed limit d c / g).
  for (double c : {1e-4, 1.0, 1.2822}) {
    const double t = fall_time(0.759, 0.04, c);
    EXPECT_NEAR(t, brute_fall_time(0.759, 0.04, c), 2e-4 * t) << "drag " << c;
  }
  const double strong = fall_time(0.759, 0.04, 100.0);
  EXPECT_NEAR(strong, 0.759 * 100.0 / 0.04 + 1 / 100.0, 1e-6 * strong);
  EXPECT_TRUE(std::isinf(fall_time(1.0, 0.0, 1.0)));
  EXPECT_EQ(fall_time(0.0, 1.0, 1.0), 0.0);
}

TEST(SettleCriterion, DerivedMinimumTimeOfTheCiCase) {
  Case c = read_case_file(std::string(CLAYDEM_SOURCE_DIR) + "/cases/ci/B.toml");
  ASSERT_EQ(c.stages[0].type, "settle");
  const int n = 31;
  // Cylinder 2.4 x 3.0 um, 31 platelets: spacing (V / N)^(1/3).
  const double spacing = std::cbrt(M_PI * 1.2 * 1.2 * 3.0 / n);
  EXPECT_NEAR(mean_platelet_spacing(c.scene, n), spacing, 1e-12);
  const double drag = -std::log(c.stages[0].scale_factor) / c.stages[0].scale_interval;
  EXPECT_NEAR(settle_drag(c.stages[0]), drag, 1e-12);
  const double g = c.gravity * c.speed.gravity_factor;
  EXPECT_NEAR(derived_settle_min_time(c, c.stages[0], n), fall_time(spacing, g, drag), 1e-9);
  // The paper's protocol: real gravity, x0.99 every 100 us: essentially free fall over the spacing (~390 us).
  Case ref = read_case_file(std::string(CLAYDEM_SOURCE_DIR) + "/cases/ci/B.toml", {"speed.preset=\"reference\""});
  const double t_ref = derived_settle_min_time(ref, ref.stages[0], n);
  EXPECT_NEAR(t_ref, std::sqrt(2 * spacing / 1e-5), 0.01 * t_ref);
  // No gravity in the stage: nothing to wait for.
  Case off = read_case_file(std::string(CLAYDEM_SOURCE_DIR) + "/cases/ci/B.toml", {"speed.gravity_factor=0.0"});
  EXPECT_EQ(derived_settle_min_time(off, off.stages[0], n), 0.0);
  EXPECT_FALSE(support_required(off, off.stages[0], 3));
  EXPECT_TRUE(support_required(c, c.stages[0], 3));
  EXPECT_FALSE(support_required(c, c.stages[0], 0));
}

TEST(SettleCriterion, SupportIsAContactChainToAWall) {
  // 0 touches a wall; 0-1-2 a chain; 3-4 a cluster touching nothing; 5 alone.
  const std::vector<std::pair<int, int>> contacts = {{0, 1}, {1, 2}, {3, 4}};
  std::vector<bool> wall(6, false);
  wall[0] = true;
  EXPECT_EQ(unsupported_platelets(6, contacts, wall), 3);
  wall[4] = true;  // the cluster lands
  EXPECT_EQ(unsupported_platelets(6, contacts, wall), 1);
  wall[5] = true;
  EXPECT_EQ(unsupported_platelets(6, contacts, wall), 0);
}

TEST(SettleCriterion, SupportOfAStackFromItsGeometry) {
  // Three platelets stacked at the FF equilibrium on the bottom platen: all supported. Lifting the top one
  // clear of the stack leaves it unsupported; lifting the whole stack off the platen leaves all three.
  Case c = experiment_case_from_text(experiment_stack_case("", ""), "stack_support.toml");
  const PlateletTemplate t = make_template(c);
  Scene sc = build_scene(c, t);
  AnalysisOptions ao;
  ao.cutoff = c.law_shape.cutoff;
  ao.threads = 1;
  EXPECT_EQ(unsupported_platelets(analyze(t, ao, sc.state, sc.walls, sc.box)), 0);
  PlateletState lifted = sc.state;
  lifted.pos[2].z += 0.05;
  EXPECT_EQ(unsupported_platelets(analyze(t, ao, lifted, sc.walls, sc.box)), 1);
  PlateletState floating = sc.state;
  for (int p = 0; p < floating.count(); ++p) floating.pos[p].z += 0.05;
  EXPECT_EQ(unsupported_platelets(analyze(t, ao, floating, sc.walls, sc.box)), 3);
}

TEST(SettleCriterion, RealGravityCiCaseDoesNotSettleBeforeItFalls) {
  // Issue 11: with gravity x1 and x0.99 every 100 us the CI case B used to report "settled" after 3 us, at
  // rest before the fall. Run its settle stage for 4 us (10000 steps): the platelets are slow enough for the
  // old criterion (checked here from the reports), but they are neither in equilibrium nor supported, and the
  // stage cannot settle before the fall time (~390 us), which the fidelity report names.
  Case c = read_case_file(std::string(CLAYDEM_SOURCE_DIR) + "/cases/ci/B.toml",
                          {"speed.gravity_factor=1.0", "stages.0.scale_interval=100.0", "stages.0.max_time=4.0",
                           "fidelity.barriers=false"});
  c.stages.resize(1);
  RunOptions o;
  o.quiet = true;
  o.write_outputs = false;
  o.threads = 2;
  int checks = 0, slow_checks = 0;
  double max_unbalanced = 0;
  o.on_check = [&](const Simulation& s) {
    auto& b = const_cast<Simulation&>(s).backend();
    const StepReport r = b.report();
    ++checks;
    const auto& st = s.config().stages[0];
    if (r.kinetic_energy / s.scene().state.count() < st.ke_per_platelet && r.max_speed < st.max_speed) ++slow_checks;
    max_unbalanced = std::max(max_unbalanced, r.unbalanced_ratio());
  };
  Simulation sim(std::move(c), o);
  sim.run();
  ASSERT_EQ(sim.results().size(), 1u);
  EXPECT_FALSE(sim.results()[0].criterion_met);
  EXPECT_GE(checks, 3);
  EXPECT_EQ(slow_checks, checks) << "the old criterion (slowness only) would have been met";
  EXPECT_GT(max_unbalanced, 0.5);  // free fall: the net force is the weight
  EXPECT_THAT(sim.fidelity_report(), AllOf(HasSubstr("cannot settle"), HasSubstr("NOT settled")));
}

TEST(SettleCriterion, AStackOnThePlatenUnderGravitySettles) {
  // A genuinely settled sample: three platelets stacked at the FF equilibrium on the bottom platen, gravity
  // x4e5 (4 um/us^2: weight 0.27 nN against the FF well of 9.9 nN), drag 1 /us. The stack rings in its wells
  // with ~1e-3 fJ for microseconds at this drag, so the slowness bounds are loose here; what is tested is
  // equilibrium (unbalanced ratio, measured 0.007 to 0.058 while it rings at x1e4), support, and the derived
  // minimum time: the fall over the mean spacing (V / 3)^(1/3) of the 1.3 x 0.2 um cylinder. The stack
  // settles right after it, with no fidelity error.
  const char* stages = R"(
[[stages]]
type = "settle"
name = "rest"
max_time = 3.0
check_interval = 0.05
scale_factor = 0.99
scale_interval = 0.01
ke_per_platelet = 5e-3
max_speed = 0.5
unbalanced = 0.1
window = 2
)";
  std::string text = experiment_stack_case(stages, "");
  text.replace(text.find("height = 0.3"), 12, "height = 0.2");
  text.replace(text.find("gravity_factor = 0.0"), 20, "gravity_factor = 4e5");
  Case c = experiment_case_from_text(text, "stack_gravity.toml");
  const double fall = derived_settle_min_time(c, c.stages[0], 3);
  EXPECT_NEAR(fall, fall_time(std::cbrt(M_PI * 0.65 * 0.65 * 0.2 / 3), 4.0, -std::log(0.99) / 0.01), 1e-9);
  RunOptions o;
  o.quiet = true;
  o.write_outputs = false;
  o.threads = 2;
  Simulation sim(std::move(c), o);
  sim.run();
  ASSERT_EQ(sim.results().size(), 1u);
  const auto& r = sim.results()[0];
  EXPECT_TRUE(r.criterion_met);
  EXPECT_GE(r.sim_time, fall * (1 - 1e-9));
  EXPECT_LT(r.sim_time, fall + 0.5);
  EXPECT_THAT(sim.fidelity_report(), AllOf(HasSubstr("settled after"), Not(HasSubstr("ERROR"))));
}

TEST(SettleCriterion, MetBeforeTheFallIsAFidelityError) {
  // The same stack with min_time = 0: it meets every other condition at once, before any fall was possible.
  const char* stages = R"(
[[stages]]
type = "settle"
name = "rest"
max_time = 3.0
check_interval = 0.05
scale_factor = 0.99
scale_interval = 0.01
ke_per_platelet = 5e-3
max_speed = 0.5
unbalanced = 0.1
window = 2
min_time = 0.0
)";
  std::string text = experiment_stack_case(stages, "");
  text.replace(text.find("height = 0.3"), 12, "height = 0.2");
  text.replace(text.find("gravity_factor = 0.0"), 20, "gravity_factor = 4e5");
  RunOptions o;
  o.quiet = false;  // the console lines too: the stage's criterion is printed at its start
  o.write_outputs = false;
  o.threads = 2;
  Simulation sim(experiment_case_from_text(text, "stack_early.toml"), o);
  testing::internal::CaptureStdout();
  sim.run();
  const std::string console = testing::internal::GetCapturedStdout();
  ASSERT_EQ(sim.results().size(), 1u);
  EXPECT_TRUE(sim.results()[0].criterion_met);
  EXPECT_THAT(sim.fidelity_report(), HasSubstr("before the physics of settling happened"));
  EXPECT_THAT(console, AllOf(HasSubstr("[rest] settle: dt"), HasSubstr("unbalanced < 0.1 and every platelet supported"),
                             HasSubstr("after at least 0 us (min_time)"), HasSubstr("[rest] settled after"),
                             Not(HasSubstr("compress:"))));
}

TEST(SpeedPresets, PresetFillsMissingKeysAndExplicitKeysWin) {
  const std::string ci = std::string(CLAYDEM_SOURCE_DIR) + "/cases/ci/B.toml";
  Case ref = read_case_file(ci, {"speed.preset=\"reference\""});
  EXPECT_EQ(ref.speed.preset, "reference");
  EXPECT_EQ(ref.speed.gravity_factor, 1.0);
  EXPECT_EQ(ref.speed.density_scale, 1.0);
  const StageConfig& s = ref.stages[0];
  EXPECT_EQ(s.dt_scale, 1.0);
  EXPECT_EQ(s.scale_factor, 0.99);
  EXPECT_EQ(s.scale_interval, 100.0);
  EXPECT_EQ(s.unbalanced, 0.01);
  EXPECT_EQ(ref.stages[1].local_damping, 0.02);
  EXPECT_EQ(ref.stages[1].servo_inertial_cap, 1e-3);
  EXPECT_EQ(ref.stages[1].consecutive, 5);
  // The resolved case holds the preset name and the values it filled in.
  EXPECT_THAT(ref.resolved_toml, AllOf(HasSubstr("preset = 'reference'"), HasSubstr("scale_interval = 100")));
  // An explicit key (here from --set) wins over the preset.
  Case mixed = read_case_file(ci, {"speed.preset=\"reference\"", "speed.gravity_factor=50.0", "stages.0.dt_scale=2.0"});
  EXPECT_EQ(mixed.speed.gravity_factor, 50.0);
  EXPECT_EQ(mixed.stages[0].dt_scale, 2.0);
  EXPECT_EQ(mixed.stages[0].scale_interval, 100.0);
  // Quick is what the CI cases select: the same options they ran with before presets.
  Case quick = read_case_file(ci);
  EXPECT_EQ(quick.speed.preset, "quick");
  EXPECT_EQ(quick.speed.gravity_factor, 4000.0);
  EXPECT_EQ(quick.stages[0].dt_scale, 8.0);
  EXPECT_EQ(quick.stages[0].scale_factor, 0.95);
  EXPECT_EQ(quick.stages[0].scale_interval, 0.04);
  EXPECT_EQ(quick.stages[1].dt_scale, 3.0);
  EXPECT_EQ(quick.stages[1].local_damping, 0.1);
}

TEST(SpeedPresets, UnknownPresetIsAClearError) {
  const std::string ci = std::string(CLAYDEM_SOURCE_DIR) + "/cases/ci/B.toml";
  try {
    read_case_file(ci, {"speed.preset=\"fastest\""});
    FAIL() << "expected a CaseError";
  } catch (const CaseError& e) {
    EXPECT_THAT(std::string(e.what()),
                AllOf(HasSubstr("B.toml"), HasSubstr("speed.preset"), HasSubstr("fastest"), HasSubstr("\"reference\"")));
  }
}

TEST(SpeedPresets, FidelityWarnsOnEveryOptionOutsideTheValidatedRange) {
  const std::string ci = std::string(CLAYDEM_SOURCE_DIR) + "/cases/ci/B.toml";
  // The reference protocol is inside every validated range.
  EXPECT_TRUE(unvalidated_options(read_case_file(ci, {"speed.preset=\"reference\""})).empty());
  // Each option moved alone out of its range gets exactly one warning naming it.
  const std::vector<std::pair<std::string, std::string>> moves = {
      {"speed.gravity_factor=10.0", "speed.gravity_factor"},
      {"speed.density_scale=100.0", "speed.density_scale"},
      {"stages.0.dt_scale=2.0", "settle.dt_scale"},
      {"stages.0.scale_interval=1.0", "settle.drag"},
      {"stages.0.ke_per_platelet=1e-6", "settle.ke_per_platelet"},
      {"stages.1.local_damping=0.1", "compress.local_damping"},
      {"stages.1.tolerance=0.05", "compress.tolerance"},
      {"stages.2.consecutive=3", "compress.consecutive"},
      {"stages.1.servo.inertial_cap=0.0", "compress.servo.inertial_cap"},
      {"platelet.face_spacing=0.064", "platelet.face_spacing"},
      {"platelet.edge_spacing=0.04", "platelet.edge_spacing"},
  };
  for (const auto& [set, name] : moves) {
    const auto w = unvalidated_options(read_case_file(ci, {"speed.preset=\"reference\"", set}));
    ASSERT_EQ(w.size(), 1u) << set;
    EXPECT_THAT(w[0], AllOf(HasSubstr(name), HasSubstr("validated range"))) << set;
  }
  // A loading option the study measured says what it measured; one it did not says so.
  const auto damping = unvalidated_options(read_case_file(ci, {"speed.preset=\"reference\"", "stages.1.local_damping=0.1"}));
  ASSERT_EQ(damping.size(), 1u);
  EXPECT_THAT(damping[0], AllOf(HasSubstr("measured: CI cases"), HasSubstr("2.538"), Not(HasSubstr("not been measured"))));
  const auto gravity = unvalidated_options(read_case_file(ci, {"speed.preset=\"reference\"", "speed.gravity_factor=10.0"}));
  ASSERT_EQ(gravity.size(), 1u);
  EXPECT_THAT(gravity[0], AllOf(HasSubstr("measured: settled e of reduced case B"), HasSubstr("11.09"),
                                HasSubstr("\"Weight and impact speed\""), Not(HasSubstr("stress filter"))));
  // The template's resolution (session 15): a coarser template quotes its measured cost in loaded e.
  const auto coarse = unvalidated_options(read_case_file(ci, {"speed.preset=\"reference\"", "platelet.face_spacing=0.048"}));
  ASSERT_EQ(coarse.size(), 1u);
  EXPECT_THAT(coarse[0], AllOf(HasSubstr("platelet.face_spacing = 0.048"), HasSubstr("2.51-3.38"),
                               HasSubstr("\"The template's resolution\"")));
  const auto density = unvalidated_options(read_case_file(ci, {"speed.preset=\"reference\"", "speed.density_scale=100.0"}));
  ASSERT_EQ(density.size(), 1u);
  EXPECT_THAT(density[0], HasSubstr("has not been measured"));
  // The quick preset is outside on many options, gravity first among them.
  const auto q = unvalidated_options(read_case_file(ci));
  EXPECT_GE(q.size(), 8u);
  EXPECT_THAT(q[0], HasSubstr("speed.gravity_factor = 4000"));
}

TEST(SpeedPresets, CommittedCasesSelectAPresetOrSayWhatWasMeasured) {
  // Every committed experiment case reads; the CI cases (and their coarser-template variants) select the quick
  // preset, the paper and reduced cases (explicit options) say in their comments that the options are not
  // measured against the reference.
  int n = 0;
  for (const char* dir : {"ci", "reduced", "paper", "template"})
    for (const auto& e : std::filesystem::directory_iterator(std::string(CLAYDEM_SOURCE_DIR) + "/cases/" + dir)) {
      if (e.path().extension() != ".toml" || e.path().filename() == "common.toml") continue;
      SCOPED_TRACE(e.path().string());
      const Case c = read_case_file(e.path().string());
      std::ifstream in(e.path());
      const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
      if (std::string(dir) == "ci" || std::string(dir) == "template")
        EXPECT_EQ(c.speed.preset, "quick");
      else
        EXPECT_THAT(text, HasSubstr("NOT measured"));
      ++n;
    }
  EXPECT_EQ(n, 22);
}

}  // namespace claydem::test
