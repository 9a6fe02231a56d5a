#include "energy_trace.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

namespace claydem {

EnergyTrace trace_energy(Backend& b, const Dynamics& dyn, long long steps, long long every, double blowup_factor) {
  EnergyTrace o;
  o.e0 = b.report().kinetic_energy + b.potential_energy();
  const double scale = std::max(std::fabs(o.e0), b.report().kinetic_energy);
  std::vector<double> ts, es;
  for (long long i = 0; i < steps; i += every) {
    b.advance(static_cast<int>(every), dyn);
    const StepReport r = b.report();
    const double e = r.kinetic_energy + b.potential_energy();
    o.steps_done = i + every;
    if (blowup_factor > 0 && (!std::isfinite(e) || std::fabs(e - o.e0) > blowup_factor * scale)) {
      o.blew_up = true;
      break;
    }
    ts.push_back(o.steps_done * dyn.dt);
    es.push_back(e);
    o.max_dev = std::max(o.max_dev, std::fabs(e - o.e0));
    o.peak_ke = std::max(o.peak_ke, r.kinetic_energy);
    o.peak_pairs = std::max(o.peak_pairs, r.interacting_pairs);
  }
  double mt = 0, me = 0;
  for (size_t k = 0; k < ts.size(); ++k) mt += ts[k] / ts.size(), me += es[k] / ts.size();
  double sxy = 0, sxx = 0;
  for (size_t k = 0; k < ts.size(); ++k) sxy += (ts[k] - mt) * (es[k] - me), sxx += (ts[k] - mt) * (ts[k] - mt);
  o.drift = sxx > 0 ? sxy / sxx * (o.steps_done * dyn.dt) : 0;
  return o;
}

}  // namespace claydem
