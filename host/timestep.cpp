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

TimeStepEstimate estimate_time_step(const Case& c, const PlateletTemplate& t, const LawTable& law) {
  TimeStepEstimate e;
  const double cut = law.shape.cutoff;
  // Scan from the cutoff inwards for the first change of sign from attraction to repulsion.
  const int n = 80;
  double prev_s = cut, prev_f = ff_platelet_force(t, law, cut * 0.999);
  for (int i = 1; i <= n; ++i) {
    const double s = cut * (1.0 - static_cast<double>(i) / (n + 1));
    const double f = ff_platelet_force(t, law, s);
    if (prev_f < 0 && f >= 0) {
      double lo = s, hi = prev_s;  // f(lo) >= 0, f(hi) < 0
      for (int k = 0; k < 40; ++k) {
        const double mid = 0.5 * (lo + hi);
        (ff_platelet_force(t, law, mid) >= 0 ? lo : hi) = mid;
      }
      e.s0 = 0.5 * (lo + hi);
      break;
    }
    prev_s = s;
    prev_f = f;
  }
  const double sc = e.s0 > 0 ? 0.75 * e.s0 : 0.2 * cut;
  const double h = 1e-3 * sc;
  e.stiffness = std::fabs(ff_platelet_force(t, law, sc - h) - ff_platelet_force(t, law, sc + h)) / (2 * h);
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
