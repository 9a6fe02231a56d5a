// Long undamped runs (issue 13): velocity Verlet with the DLM rotation splitting is symplectic, so the total
// energy of a bound system fluctuates by O((w dt)^2) around its start and does not drift. Two platelets bound in
// the face-to-face well (sliding and spinning, so sphere pairs keep crossing the cutoff), 1e5 steps with the
// automatic step, energy sampled every 200 steps, then the same span at half the step. The hard cutoff adds an
// O(F(cutoff) v dt) error per crossing (test_dynamics.cpp), a first-order part: measured, the fluctuation shrank
// 2.6-2.9x at dt/2 (between first and second order), the fitted drift 7.7x.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <iostream>
#include <random>
#include <vector>

#include "case.hpp"
#include "energy_trace.hpp"
#include "test_helpers.hpp"
#include "timestep.hpp"

using namespace claydem;
using namespace claydem::test;

namespace {

// Energy every `every` steps over `steps` (trace_energy: drift is the least-squares slope of E(t) times the run time).
EnergyTrace run_undamped(const PlateletState& s, double dt, long long steps, long long every) {
  const PlateletTemplate& t = default_template();
  auto b = make_cpu_backend();
  b->initialize(make_setup(t, test_law(), Box{}, {}, 2), s);
  Dynamics dyn;
  dyn.dt = dt;
  return trace_energy(*b, dyn, steps, every);
}

double automatic_dt() {
  Case c;
  return estimate_time_step(c, default_template(), test_law()).dt;
}

// Bounds stated per system: fluctuation |E - E0| and fitted secular drift over the run, both relative to the
// peak kinetic energy; the fluctuation at dt/2 must shrink by `ratio_lo` .. `ratio_hi`.
struct Bounds {
  double fluctuation, drift, ratio_lo = 2.0, ratio_hi = 6.0;
  long long min_pairs;
};

void check(const char* what, const PlateletState& s, long long steps, const Bounds& bound) {
  const double dt = automatic_dt();
  const long long every = std::max(1LL, steps / 500);
  const EnergyTrace a = run_undamped(s, dt, steps, every);
  const EnergyTrace h = run_undamped(s, 0.5 * dt, 2 * steps, 2 * every);  // the same span and sample times at half the step
  std::cout << "[energy drift] " << what << ": " << s.count() << " platelets, dt " << dt << " us, " << steps
            << " steps, peak KE " << a.peak_ke << " fJ, peak pairs " << a.peak_pairs << ", max |E - E0|/KEpeak "
            << a.max_dev / a.peak_ke << " (dt/2: " << h.max_dev / h.peak_ke << "), fitted drift over the run/KEpeak "
            << a.drift / a.peak_ke << " (dt/2: " << h.drift / h.peak_ke << ")\n";
  ASSERT_GT(a.peak_pairs, bound.min_pairs) << what << ": the platelets must interact throughout";
  EXPECT_LT(a.max_dev, bound.fluctuation * a.peak_ke) << what;
  EXPECT_LT(std::fabs(a.drift), bound.drift * a.peak_ke) << what;
  const double ratio = (a.max_dev / a.peak_ke) / (h.max_dev / h.peak_ke);
  EXPECT_GT(ratio, bound.ratio_lo) << what << ": at least first order";
  EXPECT_LT(ratio, bound.ratio_hi) << what << ": at most second order";
}

// Steps of the many-platelet run: CI's short form by default; CLAYDEM_DRIFT_STEPS=100000 gives the long form
// (scripts/measure_energy_drift.sh; the figures are in docs/TESTING.md).
long long many_platelet_steps() {
  const char* env = std::getenv("CLAYDEM_DRIFT_STEPS");
  return env ? std::max(1000LL, std::atoll(env)) : 2000LL;
}

}  // namespace

TEST(EnergyDrift, TwoPlateletsBoundInTheWell) {
  const PlateletTemplate& t = default_template();
  PlateletState s;
  const Quat qb = quat_from_axis_angle({0, 0, 1}, 0.41);
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add(place_at_separation(t, {0, 0, 0}, {1, 0, 0, 0}, qb, {0.03, -0.02, 1.0}, 0.0022), qb);
  s.vel[1] = {0.004, 0.0, -0.02};  // bound: far below the well's depth
  s.angmom[1] = {0.0, 0.0, t.inertia.z * 0.05};
  // Stated bounds (measured 2e-4 and 2e-4): fluctuation below 1% of the peak kinetic energy and secular drift
  // over the whole run below 0.2% of it; the fluctuation at dt/2 at least 2x smaller (no worse than first order)
  // and not more than 6x (nothing better than second order can be right).
  check("two platelets in the FF well", s, 100000, Bounds{1e-2, 2e-3, 2.0, 6.0, 100});
}

// Thirty platelets: six stacks of four (gaps 0.0015-0.006 um, so every stack starts away from its wells and
// oscillates) with edges of neighbouring stacks in reach, six randomly oriented platelets pressed against them,
// random small velocities and spins, no walls, no damping.
TEST(EnergyDrift, ThirtyPlateletsInStacksAndAtRandom) {
  const PlateletTemplate& t = default_template();
  DenseOptions o;
  o.columns_x = 3;
  o.columns_y = 2;
  o.stack_height = 4;
  o.free_platelets = 6;
  o.min_sep = 0.0015;
  o.seed = 30;
  PlateletState s = dense_configuration(t, o);
  ASSERT_EQ(s.count(), 30);
  std::mt19937_64 rng(7);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int p = 0; p < s.count(); ++p) {
    s.vel[p] = {0.004 * g(rng), 0.004 * g(rng), 0.004 * g(rng)};
    s.angmom[p] = {t.inertia.x * 0.01 * g(rng), t.inertia.y * 0.01 * g(rng), t.inertia.z * 0.02 * g(rng)};
  }
  check("thirty platelets", s, many_platelet_steps(), Bounds{1e-2, 2e-3, 2.0, 6.0, 5000});
}
