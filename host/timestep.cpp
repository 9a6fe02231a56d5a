#include "timestep.hpp"

#include <cmath>

#include "reference_forces.hpp"

namespace claydem {

double ff_platelet_force(const PlateletTemplate& t, const LawTable& law, double s) {
  // A fixed, irrational-ish relative twist keeps the two lattices out of register.
  const Quat twist = quat_from_axis_angle({0, 0, 1}, 0.3217);
  const PairProbe p = probe_pair(t, law, {0, 0, 0}, {1, 0, 0, 0}, {0, 0, t.thickness + s}, twist);
  return p.force_on_b.z;
}

void ff_equilibrium(const PlateletTemplate& t, const LawTable& law, double& s0, double& k_ff) {
  const double cut = law.shape.cutoff;
  s0 = 0;
  double prev_g = 0.05 * cut, prev_f = ff_platelet_force(t, law, prev_g);
  for (int i = 1; i <= 200 && s0 == 0; ++i) {
    const double g = 0.05 * cut + 0.95 * cut * i / 200.0;
    const double f = ff_platelet_force(t, law, g);
    if (prev_f > 0 && f <= 0) {
      double lo = prev_g, hi = g;  // f(lo) > 0 >= f(hi)
      for (int k = 0; k < 40; ++k) {
        const double mid = 0.5 * (lo + hi);
        (ff_platelet_force(t, law, mid) > 0 ? lo : hi) = mid;
      }
      s0 = 0.5 * (lo + hi);
    }
    prev_g = g;
    prev_f = f;
  }
  if (s0 == 0) s0 = 0.2 * cut;  // no well: a purely repulsive law; stiffness taken well inside the cutoff
  const double sc = 0.75 * s0;
  const double h = 1e-3 * sc;
  k_ff = std::fabs(ff_platelet_force(t, law, sc - h) - ff_platelet_force(t, law, sc + h)) / (2 * h);
}

TimeStepEstimate estimate_time_step(const Case& c, const PlateletTemplate& t, const LawTable& law) {
  TimeStepEstimate e;
  ff_equilibrium(t, law, e.s0, e.stiffness);
  e.critical = 2.0 * std::sqrt(t.mass / (c.time.contacts * std::max(e.stiffness, 1e-30)));
  if (c.time.dt) {
    e.dt = *c.time.dt;
    e.automatic = false;
  } else {
    e.dt = c.time.factor * e.critical;
  }
  return e;
}

}  // namespace claydem
