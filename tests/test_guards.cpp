// Divergence guards (host/stages/guards.hpp): each check trips on what it is for and not on a sound state,
// the run stops with a message naming the step, the platelets and the likely cause, exits with its own code,
// and leaves the last good checkpoint as it was.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cmath>
#include <filesystem>

#include "checkpoint.hpp"
#include "simulation.hpp"
#include "stages/guards.hpp"
#include "test_helpers.hpp"

using ::testing::AllOf;
using ::testing::HasSubstr;

namespace claydem::test {

std::string experiment_stack_case(const std::string& stages, const std::string& extra);  // test_experiment.cpp
Case experiment_case_from_text(const std::string& text, const std::string& name);

namespace {

GuardLimits limits() {
  GuardLimits g;
  g.dt = 1e-3;
  g.max_step_displacement = 1e-3;
  g.cutoff = 0.01;
  g.r_min = 2e-4;
  return g;
}

bool has_kind(const std::vector<GuardFinding>& f, GuardKind k) {
  for (const auto& x : f)
    if (x.kind == k) return true;
  return false;
}

const GuardFinding* find_kind(const std::vector<GuardFinding>& f, GuardKind k) {
  for (const auto& x : f)
    if (x.kind == k) return &x;
  return nullptr;
}

}  // namespace

TEST(Guards, StepBoundIsHalfTheFFGap) {
  EXPECT_DOUBLE_EQ(step_displacement_limit(0.002, 0.01), 0.001);
  EXPECT_DOUBLE_EQ(step_displacement_limit(0.0, 0.01), 0.001);  // no FF equilibrium: a tenth of the cutoff
}

TEST(Guards, ReportChecksTripOnEachSignalAndNotOnASoundReport) {
  const GuardLimits g = limits();
  StepReport ok;
  ok.kinetic_energy = 1e-3;
  ok.max_speed = 0.99;  // 0.99e-3 um per step: just inside the 1e-3 bound
  EXPECT_TRUE(check_report(ok, g).empty());

  StepReport fast = ok;
  fast.max_speed = 1.01;
  EXPECT_TRUE(has_kind(check_report(fast, g), GuardKind::Speed));

  StepReport clamped = ok;
  clamped.clamped_pairs = 3;
  clamped.max_contact_sum = 3.5e6;
  const auto fc = check_report(clamped, g);
  ASSERT_TRUE(has_kind(fc, GuardKind::Clamped));
  EXPECT_THAT(find_kind(fc, GuardKind::Clamped)->what, AllOf(HasSubstr("3 sphere pair"), HasSubstr("r_min")));

  StepReport range = ok;
  range.sum_out_of_range = true;
  EXPECT_TRUE(has_kind(check_report(range, g), GuardKind::SumRange));

  StepReport flag = ok;
  flag.nonfinite = true;
  EXPECT_TRUE(has_kind(check_report(flag, g), GuardKind::NonFinite));
  StepReport nan_ke = ok;
  nan_ke.kinetic_energy = NAN;
  EXPECT_TRUE(has_kind(check_report(nan_ke, g), GuardKind::NonFinite));
  StepReport inf_speed = ok;
  inf_speed.max_speed = INFINITY;
  EXPECT_TRUE(has_kind(check_report(inf_speed, g), GuardKind::NonFinite));
}

TEST(Guards, StateChecksNameTheirPlatelets) {
  const PlateletTemplate& t = default_template();
  const GuardLimits g = limits();
  // A 2.4 um cylinder with both platens, as the CI cases.
  ContainerConfig k;
  k.type = "cylinder";
  k.diameter = 2.4;
  k.height = 3.0;
  k.top_platen = true;
  const auto walls = make_container_walls(k);
  PlateletState s;
  for (int i = 0; i < 5; ++i) s.add({0.0, 0.0, 0.2 + 0.3 * i}, Quat{1, 0, 0, 0});
  for (int i = 0; i < 5; ++i) s.id[i] = 100 + i;
  EXPECT_TRUE(check_state(s, walls, Box{}, t, g).empty());

  // A centre 0.5 cutoff beyond the cylinder is within the tolerance; 2 cutoffs beyond is outside.
  PlateletState near = s;
  near.pos[1] = {1.2 + 0.005, 0, 0.5};
  EXPECT_FALSE(has_kind(check_state(near, walls, Box{}, t, g), GuardKind::Outside));
  PlateletState bad = s;
  bad.pos[1] = {1.2 + 0.02, 0, 0.5};
  bad.pos[2].z = -0.05;                                      // below the bottom platen
  bad.pos[3].x = NAN;                                        // non-finite
  bad.vel[4] = {0, 0, -1.5};                                 // 1.5e-3 um per step > 1e-3
  bad.angmom[0] = {0, 0, 1.1e-3 / (t.bounding_radius * g.dt) * t.inertia.z};  // rim 1.1e-3 um per step
  const auto f = check_state(bad, walls, Box{}, t, g);
  ASSERT_TRUE(has_kind(f, GuardKind::Outside));
  EXPECT_EQ(find_kind(f, GuardKind::Outside)->ids, (std::vector<int>{101, 102}));
  ASSERT_TRUE(has_kind(f, GuardKind::NonFinite));
  EXPECT_EQ(find_kind(f, GuardKind::NonFinite)->ids, (std::vector<int>{103}));
  ASSERT_TRUE(has_kind(f, GuardKind::Speed));
  EXPECT_EQ(find_kind(f, GuardKind::Speed)->ids, (std::vector<int>{104}));
  ASSERT_TRUE(has_kind(f, GuardKind::Spin));
  EXPECT_EQ(find_kind(f, GuardKind::Spin)->ids, (std::vector<int>{100}));

  // Along a periodic z the platens bound nothing: a centre below z = 0 is not "outside" there.
  Box periodic_z;
  periodic_z.periodic[2] = true;
  periodic_z.lo = {-2, -2, -1};
  periodic_z.hi = {2, 2, 4};
  PlateletState low = s;
  low.pos[2].z = -0.05;
  EXPECT_FALSE(has_kind(check_state(low, walls, periodic_z, t, g), GuardKind::Outside));
}

TEST(Guards, OverlapFinderUsesEachPlateletsVariant) {
  const PlateletTemplate& t = default_template();
  const Quat q{1, 0, 0, 0};
  PlateletState s;
  s.add({0, 0, 0}, q);
  s.add({0, 0, 0}, q);
  s.add({3, 0, 0}, q);
  s.id = {0, 5, 9};
  // Platelet id 5 (variant 5) face to face above id 0 at a closest sphere gap of 1e-4 um: closer than r_min
  // = 2e-4. The gap is measured with the variants the ids select (brute force below), so a finder that used
  // variant 0 for both would measure another gap.
  const Vec3* o0 = t.offsets(0);
  const Vec3* o5 = t.offsets(template_variant(5, t.variants));
  auto gap_at = [&](double z) {
    double best = INFINITY;
    for (int i = 0; i < t.count(); ++i)
      for (int j = 0; j < t.count(); ++j)
        best = std::min(best, norm(Vec3{0, 0, z} + o5[j] - o0[i]) - t.radius[i] - t.radius[j]);
    return best;
  };
  double lo = 0.02, hi = 0.06;
  for (int it = 0; it < 50; ++it) {
    const double mid = 0.5 * (lo + hi);
    (gap_at(mid) < 1e-4 ? lo : hi) = mid;
  }
  s.pos[1] = {0, 0, hi};
  const auto close = platelet_pairs_closer_than(t, s, Box{}, 2e-4);
  ASSERT_EQ(close.size(), 1u);
  EXPECT_EQ(close[0], (std::pair<int, int>{0, 5}));
  EXPECT_TRUE(platelet_pairs_closer_than(t, s, Box{}, 0.5e-4).empty());
}

TEST(Guards, EnergyLedgerAllowsWorkAndDampingButNotGrowth) {
  EnergyLedger prev;
  std::string what;
  EXPECT_FALSE(energy_grew_without_work(prev, 100, -50, 0, 10, &what));  // no previous check: nothing to compare
  prev.have = true;
  prev.kinetic = 1.0;
  prev.potential = -10.0;
  prev.energy = prev.kinetic + prev.potential;  // -9 fJ
  // Tolerance: 0.2 (10 + 1 + |W|) + 1e-4 x 10 platelets.
  EXPECT_FALSE(energy_grew_without_work(prev, 0.5, -10.0, 0, 10, &what));    // damping removed energy
  EXPECT_FALSE(energy_grew_without_work(prev, 3.0, -10.0, 0, 10, &what));    // +2 fJ < 2.201 fJ
  EXPECT_TRUE(energy_grew_without_work(prev, 3.3, -10.0, 0, 10, &what));     // +2.3 fJ > 2.201 fJ
  EXPECT_THAT(what, HasSubstr("grew by 2.3 fJ"));
  prev.wall_work = 5.0;                                                       // the platen did 5 fJ of work
  EXPECT_FALSE(energy_grew_without_work(prev, 7.0, -10.0, 0, 10, &what));    // +6 fJ - 5 fJ < 3.201 fJ
  EXPECT_TRUE(energy_grew_without_work(prev, 12.0, -10.0, 0, 10, &what));    // +11 - 5 > 3.201
  EXPECT_TRUE(energy_grew_without_work(prev, NAN, -10.0, 0, 10, &what));
  // Gravity potential: -m g.x, so a platelet falling by 1 um under g = -0.5 gains 0.5 m of kinetic energy
  // that the potential gives back.
  PlateletState s;
  s.add({0, 0, 2}, Quat{1, 0, 0, 0});
  EXPECT_DOUBLE_EQ(gravity_potential(s, 0.1, {0, 0, -0.5}), 0.1);
}

// A sound stage, then one whose step is 100 x the sound one (26 x the critical step): the run stops in that stage with the diagnosis
// and the stage-end checkpoint of the first stage stays the last one.
TEST(Guards, TooLargeAStepStopsTheRunAndKeepsTheLastGoodCheckpoint) {
  const std::string stages = R"(
[[stages]]
type = "settle"
name = "rest"
max_time = 0.2
check_interval = 0.02
scale_factor = 0.5
scale_interval = 0.01
ke_per_platelet = 1e-6
max_speed = 5e-3
window = 2

[[stages]]
type = "settle"
name = "fast"
max_time = 50.0
check_interval = 1.0
scale_interval = 1.0
dt_scale = 100.0
gravity = false
)";
  TempDir dir("guard_dt");
  const std::string out = dir.file("run");
  RunOptions o;
  o.backend = "cpu";
  o.quiet = true;
  o.threads = 1;
  o.out_dir = out;
  Simulation sim(experiment_case_from_text(experiment_stack_case(stages, ""), "guard.toml"), o);
  sim.open_output();
  try {
    sim.run();
    FAIL() << "the run did not stop";
  } catch (const DivergenceError& e) {
    const std::string m = e.what();
    EXPECT_THAT(m, AllOf(HasSubstr("[fast] step"), HasSubstr("diverged"), HasSubstr("platelets (stable ids)"),
                         HasSubstr("likely cause: time step too large"), HasSubstr("checkpoint.bin (step")));
    EXPECT_FALSE(e.platelet_ids().empty());
    for (int id : e.platelet_ids()) EXPECT_TRUE(id >= 0 && id < 3) << id;
    EXPECT_GT(e.step(), sim.results().at(0).steps);
    EXPECT_THAT(m, HasSubstr("step " + std::to_string(e.step())));
  }
  // The checkpoint is the one written at the end of "rest": stage 1 next, at the step "rest" ended.
  const Checkpoint c = read_checkpoint(out + "/checkpoint.bin");
  EXPECT_EQ(c.progress.stage, 1);
  EXPECT_EQ(c.progress.step, sim.results().at(0).steps);
  for (const auto& p : c.state.pos) EXPECT_TRUE(std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z));
  EXPECT_TRUE(std::filesystem::exists(out + "/diverged_poses.csv"));
  for (const auto& e : std::filesystem::directory_iterator(out))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();
}

// The issue's reproduction: CI case B with a step 400 x too large ended with "cannot create std::vector
// larger than max_size()". Now: the diagnosis and exit code 3, no checkpoint.
TEST(Guards, CliCaseBWithAHugeStepGetsTheDiagnosis) {
  TempDir dir("guard_cli");
  const std::string out = dir.file("run"), log = dir.file("log.txt");
  const std::string cmd = std::string("'") + CLAYDEM_BINARY + "' run '" + CLAYDEM_SOURCE_DIR +
                          "/cases/ci/B.toml' --set time.dt=0.02 --threads 1 --backend cpu --out '" + out + "' > '" + log +
                          "' 2>&1";
  const int status = std::system(cmd.c_str());
  const std::string output = read_text(log);
  ASSERT_TRUE(WIFEXITED(status)) << output;
  EXPECT_EQ(WEXITSTATUS(status), kExitDiverged) << output;
  EXPECT_THAT(output, AllOf(HasSubstr("[settle] step "), HasSubstr("diverged"), HasSubstr("platelets (stable ids)"),
                            HasSubstr("likely cause: time step too large"), HasSubstr("no checkpoint had been written")));
  EXPECT_THAT(output, ::testing::Not(HasSubstr("max_size")));
  EXPECT_FALSE(std::filesystem::exists(out + "/checkpoint.bin"));
}

}  // namespace claydem::test
