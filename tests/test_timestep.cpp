#include <gtest/gtest.h>

#include <cmath>

#include "case.hpp"
#include "timestep.hpp"

using namespace claydem;

// The calibrated laws have a long-range hump: far out the force is attractive (the r^-5 tail), then
// repulsive (the hump), then attractive (the well), then repulsive (the core). The equilibrium is the zero
// closest to the core, which is the calibration target r0 = 0.002 um; the outer zero (~0.0055 um) sits on the
// soft hump and would give a step ~80x too large.
TEST(TimeStep, FindsTheInnerEquilibriumOfACalibratedLaw) {
  const Case c = read_case_string(demo_case_text(), "demo");
  ASSERT_GT(c.law[0].B, 0.0) << "the demo uses case B's law, whose FF class has a long-range hump";
  const PlateletTemplate t = make_template(c);
  const LawTable law = make_law_table(c);
  double s0 = 0, k = 0;
  ff_equilibrium(t, law, s0, k);
  EXPECT_NEAR(s0, 0.002, 0.0001);
  EXPECT_GT(ff_platelet_force(t, law, 0.9 * s0), 0.0);       // repulsive just inside
  EXPECT_LT(ff_platelet_force(t, law, 1.1 * s0), 0.0);       // attractive just outside
  EXPECT_GT(k, 1e5);                                          // the stiff core, not the hump (~2e2)
  Case auto_dt = c;
  auto_dt.time.dt.reset();
  const TimeStepEstimate e = estimate_time_step(auto_dt, t, law);
  EXPECT_TRUE(e.automatic);
  EXPECT_NEAR(e.dt, auto_dt.time.factor * 2.0 * std::sqrt(t.mass / (auto_dt.time.contacts * k)), 1e-15);
}
