// Shear scene: two face-to-face platelets pressed together by a small normal load, one slid past the other
// quasi-statically. At every tangential position the normal separation is relaxed so that the normal force
// balances the load (orientations held fixed); the tangential resistance is minus the force of the fixed
// platelet on the slid one along the sliding direction. Forces from probe_pair (the brute-force oracle).
#include <algorithm>
#include <cmath>

#include "calibration/calibration.hpp"
#include "reference_forces.hpp"

namespace claydem::calib {

ShearResult shear_scene(const PlateletTemplate& t, const LawTable& law, const ShearOptions& opt) {
  if (!(opt.load > 0)) throw CalibrationError("shear: the normal load must be positive (nN)");
  if (opt.steps < 1 || !(opt.distance > 0)) throw CalibrationError("shear: need steps >= 1 and distance > 0");
  ShearResult res;
  res.load = opt.load;
  const Quat qa{1, 0, 0, 0};
  for (double ang : opt.angles) {
    const Quat qb = quat_from_axis_angle({0, 0, 1}, ang);
    auto probe = [&](double x, double s) { return probe_pair(t, law, {0, 0, 0}, qa, {x, 0, t.thickness + s}, qb); };
    ShearResult::Path path;
    path.angle = ang;
    double s_prev = -1;
    for (int i = 0; i <= opt.steps; ++i) {
      const double x = opt.distance * i / opt.steps;
      auto g = [&](double s) { return probe(x, s).force_on_b.z - opt.load; };
      // Bracket the loaded equilibrium: repulsive (g > 0) inside, attractive well (g < 0) outside.
      double lo, hi;
      if (s_prev > 0) {
        lo = s_prev - 1e-4;
        hi = s_prev + 1e-4;
      } else {
        lo = 0.001;
        hi = 0.0025;
      }
      double glo = g(lo), ghi = g(hi);
      for (int k = 0; k < 40 && !(glo > 0); ++k) glo = g(lo *= 0.8);
      for (int k = 0; k < 40 && !(ghi < 0); ++k) ghi = g(hi += 2e-4);
      if (!(glo > 0 && ghi < 0))
        throw CalibrationError("shear: no loaded equilibrium found (is the load larger than the FF attraction can hold?)");
      // Illinois on the bracket.
      int side = 0;
      double s = 0.5 * (lo + hi);
      for (int k = 0; k < 60 && hi - lo > 1e-10; ++k) {
        s = (glo * hi - ghi * lo) / (glo - ghi);
        const double gs = g(s);
        if (std::fabs(gs) < 1e-9 * opt.load) break;
        if (gs > 0) {
          lo = s;
          glo = gs;
          if (side == +1) ghi *= 0.5;
          side = +1;
        } else {
          hi = s;
          ghi = gs;
          if (side == -1) glo *= 0.5;
          side = -1;
        }
      }
      s_prev = s;
      const PairProbe p = probe(x, s);
      path.x.push_back(x);
      path.s.push_back(s);
      path.Ft.push_back(-p.force_on_b.x);
    }
    double sum = 0, mx = -1e300;
    // Mean resistance over the path: trapezoidal work / distance.
    for (size_t i = 1; i < path.x.size(); ++i) sum += 0.5 * (path.Ft[i] + path.Ft[i - 1]) * (path.x[i] - path.x[i - 1]);
    for (double f : path.Ft) mx = std::max(mx, f);
    path.mean_Ft = sum / opt.distance;
    path.max_Ft = mx;
    res.paths.push_back(std::move(path));
  }
  for (const auto& p : res.paths) {
    res.mu_mean += p.mean_Ft / opt.load;
    res.mu_peak += p.max_Ft / opt.load;
  }
  res.mu_mean /= res.paths.size();
  res.mu_peak /= res.paths.size();
  return res;
}

}  // namespace claydem::calib
