// Stage types as a seam (host/stages/stage_type.hpp): a type registered from outside the core — here a
// test-only "hold" stage that advances with the walls fixed — is read, validated and run through the registry
// and StageContext like the built-in ones, with nothing in the driver naming it; an unknown type's message lists
// the registered names.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include <fmt/format.h>

#include "case.hpp"
#include "simulation.hpp"
#include "stages/stage_type.hpp"
#include "stages/stage_util.hpp"
#include "test_helpers.hpp"

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

namespace claydem::test {

Case experiment_case_from_text(const std::string& text, const std::string& name);  // test_experiment.cpp

namespace {

// Advances max_time with the walls where they are, checking every check_interval; its criterion is only time.
class HoldStage final : public StageType {
 public:
  std::string name() const override { return "hold"; }
  void read_keys(const CaseReader& r, StageConfig& st) const override {
    st.max_time = r.number("max_time", std::nullopt, 0.0, 1e12, "us", true);
  }
  std::string header_options(const StageConfig&) const override { return ", walls fixed"; }
  std::string start_lines(const Case&, const StageConfig& st, const Dynamics& dyn, int, int) const override {
    return fmt::format("[{}] hold: dt {:.3e} us for {} us, walls fixed\n", st.name, dyn.dt, st.max_time);
  }
  std::string summary(const StageConfig& st) const override { return fmt::format(", held {} us\n", st.max_time); }
  CheckLine check_line(StageContext& ctx, const StageConfig& st, const StepReport&, double, CheckTrend&) const override {
    return {fmt::format("[{}] step {}", st.name, ctx.run_progress().step), ""};
  }
  std::string met_wording() const override { return "held"; }

  bool run(StageContext& ctx, const StageConfig& st, int index) const override {
    RunProgress& p = ctx.run_progress();
    const Dynamics dyn = ctx.dynamics(st);
    ctx.set_target(0);
    if (!p.stage_started) ctx.begin_stage(st, index);
    const long long check_steps = steps_for(st.check_interval, dyn.dt), max_steps = steps_for(st.max_time, dyn.dt);
    ctx.start_check_clock();
    StepReport r = ctx.backend().report();
    for (long long done = p.step - p.stage_step0; done < max_steps; done = p.step - p.stage_step0) {
      const long long next = std::min((done / check_steps + 1) * check_steps, max_steps);
      r = ctx.advance_guarded(static_cast<int>(next - done), st, dyn);
      p.step = p.stage_step0 + next;
      p.time = p.stage_time0 + next * dyn.dt;
      ctx.guard_at_check(st, dyn, r);
      if (next < max_steps && !ctx.at_check(st, index, r, static_cast<double>(max_steps - next), CheckInfo{}))
        return false;
    }
    StageResult res;
    res.criterion_met = true;
    res.steps = p.step - p.stage_step0;
    res.sim_time = p.time - p.stage_time0;
    ctx.end_stage(st, index, res, r);
    p.stage = index + 1;
    p.stage_started = false;
    ctx.refresh_lists();
    ctx.save_checkpoint("stage end", st.name);
    return true;
  }
};

// Two platelets a micrometre apart in the CI cylinder, far from every wall, no gravity: no force acts. The lower
// one drifts at `drift` um/us along x; the upper one is at rest.
std::string hold_case(double drift, const std::string& type) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"hold\"\n[scene]\nsource = \"explicit\"\n"
    << "[[scene.platelet]]\npos = [0.0, 0.0, 1.0]\nvel = [" << fmt::format("{:e}", drift) << ", 0.0, 0.0]\n"
    << "[[scene.platelet]]\npos = [0.1, 0.0, 2.0]\nquat = [0.9, 0.1, 0.2, 0.3]\n"
    << "[scene.container]\ntype = \"cylinder\"\ndiameter = 2.4\nheight = 3.0\n"
    << "[speed]\ngravity_factor = 0.0\n[time]\ndt = 5e-5\n[fidelity]\nbarriers = false\n"
    << "[output]\nseries_interval = 0.002\nhdf5 = false\n"
    << "[[stages]]\ntype = \"" << type << "\"\nname = \"hold\"\nmax_time = 0.01\ncheck_interval = 0.002\n"
    << "gravity = false\n";
  return o.str();
}

std::string error_of(const std::string& text) {
  return thrown_message<CaseError>([&] { experiment_case_from_text(text, "stage_types.toml"); });
}

}  // namespace

TEST(StageTypes, ATypeRegisteredOutsideTheCoreRunsThroughTheRegistry) {
  const StageTypeRegistration hold(std::make_unique<HoldStage>());
  EXPECT_EQ(stage_type("hold").name(), "hold");
  EXPECT_EQ(stage_type_names(), (std::vector<std::string>{"settle", "compress", "hold"}));

  const double drift = 2e-3;  // um/us
  Case c = experiment_case_from_text(hold_case(drift, "hold"), "hold.toml");
  ASSERT_EQ(c.stages.size(), 1u);
  EXPECT_EQ(c.stages[0].type, "hold");
  EXPECT_EQ(c.stages[0].local_damping, 0.0);  // the interface's default
  TempDir dir("stage_types");
  RunOptions o;
  o.backend = "cpu";
  o.quiet = true;
  o.threads = 1;
  o.out_dir = (dir.path / "run").string();
  int checks = 0;
  o.check_callback = [&](const Simulation&, const CheckInfo& info) {
    ++checks;
    EXPECT_EQ(info.type, "hold");
    EXPECT_EQ(info.stage, "hold");
    EXPECT_EQ(info.target_index, -1);
    return true;
  };
  Simulation sim(c, o);
  PlateletState before;
  sim.backend().download(before);
  sim.run();
  ASSERT_TRUE(sim.finished());
  EXPECT_FALSE(sim.stopped());

  // 200 steps of 5e-5 us, a check every 40: four checks before the end.
  const long long steps = std::llround(0.01 / 5e-5);
  EXPECT_EQ(sim.step(), steps);
  EXPECT_EQ(checks, 4);
  ASSERT_EQ(sim.results().size(), 1u);
  EXPECT_EQ(sim.results()[0].name, "hold");
  EXPECT_EQ(sim.results()[0].type, "hold");
  EXPECT_EQ(sim.results()[0].steps, steps);
  EXPECT_TRUE(sim.results()[0].criterion_met);

  // No force acts: the drifting platelet moved by v t and nothing else changed.
  PlateletState after;
  sim.backend().download(after);
  ASSERT_EQ(after.count(), 2);
  EXPECT_NEAR(after.pos[0].x - before.pos[0].x, drift * steps * 5e-5, 1e-12);
  EXPECT_EQ(after.pos[0].y, before.pos[0].y);
  EXPECT_EQ(after.pos[0].z, before.pos[0].z);
  EXPECT_EQ(after.vel[0].x, drift);
  for (const auto& q : {&Quat::w, &Quat::x, &Quat::y, &Quat::z}) {
    EXPECT_EQ(after.quat[0].*q, before.quat[0].*q);
    EXPECT_EQ(after.quat[1].*q, before.quat[1].*q);
  }
  EXPECT_EQ(after.pos[1].x, before.pos[1].x);
  EXPECT_EQ(after.pos[1].y, before.pos[1].y);
  EXPECT_EQ(after.pos[1].z, before.pos[1].z);

  // The outputs name it like a built-in type: its stage line, its row, its restart point.
  std::ifstream in(dir.path / "run" / "stages.csv");
  std::stringstream table;
  table << in.rdbuf();
  EXPECT_THAT(table.str(), HasSubstr(fmt::format("\nhold,hold,0,1,{},", steps)));
  EXPECT_THAT(sim.fidelity_report(), HasSubstr("stage hold (hold): dt_scale 1, local_damping 0, viscous_damping 0 "
                                               "1/us, gravity off, held 0.01 us\n"));
  EXPECT_TRUE(std::filesystem::exists(dir.path / "run" / "stage_ends" / "hold.ckp"));
}

TEST(StageTypes, AnUnknownTypeIsRefusedListingTheRegisteredOnes) {
  EXPECT_THAT(error_of(hold_case(0, "cyclic")),
              AllOf(HasSubstr("[[stages]] #1: type: = \"cyclic\" is not one of \"settle\", \"compress\""),
                    Not(HasSubstr("\"hold\""))));
  {
    const StageTypeRegistration hold(std::make_unique<HoldStage>());
    EXPECT_THAT(error_of(hold_case(0, "cyclic")), HasSubstr("is not one of \"settle\", \"compress\", \"hold\""));
    EXPECT_THROW(StageTypeRegistration again(std::make_unique<HoldStage>()), std::invalid_argument);
    EXPECT_EQ(error_of(hold_case(0, "hold")), "(no error)");
  }
  // The registration ended with its scope.
  EXPECT_THAT(error_of(hold_case(0, "hold")), HasSubstr("type: = \"hold\" is not one of \"settle\", \"compress\""));
  EXPECT_THROW(stage_type("hold"), std::invalid_argument);
  try {
    stage_type("hold");
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("registered: settle, compress"));
  }
}

}  // namespace claydem::test
