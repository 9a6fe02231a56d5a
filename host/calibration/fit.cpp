// Fitting (A, B, ell) of each class to (r0, F_A, F_R) on the precomputed mean pair sums.
//
// For a class k in its own configuration the mean curve is
//     F(s) = P(s) + A [ell^alpha S_alpha(s) - ell^beta S_beta(s)] + B S_L(s)
// where P is the (fixed) contribution of the other classes' pairs in that configuration (e.g. the few
// edge-face and edge-edge pairs at the rims of two face-to-face platelets). Three nested 1-D solves, each
// bracketed and bounded:
//   A   : the attractive minimum equals F_A            (given ell and rho = B/A; closed form when P = 0)
//   rho : the repulsive maximum beyond it equals F_R   (given ell; skipped, B = 0, when F_R = 0)
//   ell : the closest zero crossing equals r0          (scan of [0.3 r0, min(4 r0, cutoff)], then refined)
// Classes are fitted in the order EE, EF, FF, EW, FW (each configuration's background comes from classes
// fitted before it) and the sweep is repeated until no parameter changes.
#include <algorithm>
#include <cstdlib>
#include <cmath>
#include <fmt/format.h>
#include <functional>
#include <limits>

#include "calibration/calibration.hpp"

namespace claydem::calib {

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Illinois (modified regula falsi) on a sign-changing bracket; f(a) and f(b) given.
double solve_bracket(const std::function<double(double)>& f, double a, double b, double fa, double fb,
                     double xtol) {
  int side = 0;
  double prev = a;
  for (int it = 0; it < 200; ++it) {
    const double c = (fa * b - fb * a) / (fa - fb);
    const double scale = std::max(std::fabs(a), std::fabs(b));
    if (!(std::fabs(b - a) > xtol * scale) || (it > 0 && std::fabs(c - prev) <= xtol * scale)) return c;
    prev = c;
    const double fc = f(c);
    if (fc == 0) return c;
    if ((fc > 0) == (fb > 0)) {
      b = c;
      fb = fc;
      if (side == -1) fa *= 0.5;
      side = -1;
    } else {
      a = c;
      fa = fc;
      if (side == +1) fb *= 0.5;
      side = +1;
    }
  }
  return 0.5 * (a + b);
}

struct Problem {
  const std::vector<double>* s;
  std::vector<double> P, Sa, Sb, SL;
  bool hasP = false;
  int alpha = 6, beta = 5;
  ClassTargets target;
  mutable std::vector<double> buf;

  const std::vector<double>& curve(double ell, double A, double B) const {
    const double la = std::pow(ell, alpha), lb = std::pow(ell, beta);
    const size_t n = Sa.size();
    buf.resize(n);
    for (size_t i = 0; i < n; ++i) buf[i] = P[i] + A * (la * Sa[i] - lb * Sb[i]) + B * SL[i];
    return buf;
  }
  CurveFeatures feat(double ell, double A, double B) const { return curve_features(*s, curve(ell, A, B)); }

  // A such that the attractive minimum is target.F_A, for given ell and rho = B / A. NaN if impossible.
  double solve_A(double ell, double rho) const {
    if (!hasP) {
      const CurveFeatures h = feat(ell, 1.0, rho);  // the shape itself
      return (h.ok && h.F_A < 0) ? target.F_A / h.F_A : kNaN;
    }
    // m(A) = minimum of P + A H, decreasing in A: bracket in log A around the P = 0 estimate.
    const CurveFeatures h0 = [&] {
      std::vector<double> H(Sa.size());
      const double la = std::pow(ell, alpha), lb = std::pow(ell, beta);
      for (size_t i = 0; i < H.size(); ++i) H[i] = la * Sa[i] - lb * Sb[i] + rho * SL[i];
      return curve_features(*s, H);
    }();
    if (!h0.ok || h0.F_A >= 0) return kNaN;
    auto g = [&](double lnA) {
      const CurveFeatures c = feat(ell, std::exp(lnA), rho * std::exp(lnA));
      return c.ok ? c.F_A - target.F_A : std::numeric_limits<double>::infinity();
    };
    double x0 = std::log(target.F_A / h0.F_A), g0 = g(x0);
    if (!std::isfinite(g0)) return kNaN;
    double x1 = x0, g1 = g0;
    const double step = g0 > 0 ? 0.1 : -0.1;  // g > 0: minimum not deep enough -> larger A
    for (int k = 0; k < 200 && (g1 > 0) == (g0 > 0); ++k) {
      x0 = x1;
      g0 = g1;
      x1 += step;
      g1 = g(x1);
      if (!std::isfinite(g1)) return kNaN;
    }
    if ((g1 > 0) == (g0 > 0)) return kNaN;
    return std::exp(solve_bracket(g, x0, x1, g0, g1, 1e-14));
  }

  struct AtEll {
    bool ok = false;
    double A = 0, B = 0;
    CurveFeatures f;
    std::string why;
  };

  AtEll at_ell(double ell) const {
    AtEll r;
    if (target.F_R == 0) {
      r.A = solve_A(ell, 0.0);
      if (!std::isfinite(r.A)) {
        r.why = "no attractive minimum";
        return r;
      }
      r.f = feat(ell, r.A, 0.0);
      r.ok = r.f.ok;
      return r;
    }
    // F_R > 0: find rho with F_R(rho) = target. F_R(0) <= 0 < target; grow rho geometrically. The physical
    // branch starts at B = 0 and ends where the repulsion fills the well; beyond it the first "zero crossing"
    // jumps to the tail of the hump (F + -> - far out), which is rejected by continuity with r0(B = 0).
    double r0_base = 0;
    {
      const double A0 = solve_A(ell, 0.0);
      if (std::isfinite(A0)) r0_base = feat(ell, A0, 0.0).r0;
    }
    if (!(r0_base > 0)) {
      r.why = "no attractive minimum";
      return r;
    }
    auto fr = [&](double lnrho, AtEll* keep) {
      const double rho = std::exp(lnrho);
      const double A = solve_A(ell, rho);
      if (!std::isfinite(A)) return kNaN;
      const CurveFeatures f = feat(ell, A, rho * A);
      if (!f.ok || f.r0 > 1.5 * r0_base || !(f.s_R > f.s_A)) return kNaN;
      if (keep) *keep = AtEll{true, A, rho * A, f, ""};
      return f.F_R - target.F_R;
    };
    double best_ratio = 0;
    double xa = std::log(1e-6), fa = fr(xa, nullptr);
    if (!std::isfinite(fa)) {
      r.why = "no attractive minimum";
      return r;
    }
    if (fa >= 0) {
      r.why = "repulsive maximum too large even for B ~ 0";
      return r;
    }
    double xb = xa, fb = fa;
    while (fb < 0) {
      xa = xb;
      fa = fb;
      best_ratio = std::max(best_ratio, fa + target.F_R);
      xb += std::log(2.0);
      if (xb > std::log(1e6)) {
        r.why = fmt::format("F_R unreachable (largest {:.4g} nN)", best_ratio);
        return r;
      }
      fb = fr(xb, nullptr);
      if (!std::isfinite(fb)) {
        // Too much repulsion removed the attractive well before F_R was reached: narrow down the largest
        // reachable F_R for the message.
        double lo = xa, hi = xb;
        for (int k = 0; k < 30; ++k) {
          const double mid = 0.5 * (lo + hi);
          const double v = fr(mid, nullptr);
          if (std::isfinite(v) && v < 0) {
            lo = mid;
            best_ratio = std::max(best_ratio, v + target.F_R);
          } else if (std::isfinite(v)) {
            xb = mid;
            fb = v;
            break;
          } else {
            hi = mid;
          }
        }
        if (!std::isfinite(fb)) {
          r.why = fmt::format("F_R unreachable: the attractive well vanishes first (largest F_R {:.4g} nN)", best_ratio);
          return r;
        }
      }
    }
    auto f = [&](double x) {
      const double v = fr(x, nullptr);
      return std::isfinite(v) ? v : 1e300;
    };
    const double x = solve_bracket(f, xa, xb, fa, fb, 1e-13);
    fr(x, &r);
    return r;
  }
};

std::vector<double> slice(const ConfigSums& c, int cls, int term) {
  std::vector<double> v(c.ns());
  for (int i = 0; i < c.ns(); ++i) v[i] = c.mean[(static_cast<size_t>(i) * kNumLawClasses + cls) * kTerms + term];
  return v;
}

LawCoeffs coeffs(const LawClassParams& p, const LawShape& s) { return make_coeffs(p, s); }

// Fits one class with the others fixed.
LawClassParams fit_class(const Sums& sums, int k, const std::array<LawClassParams, kNumLawClasses>& cur,
                         const ClassTargets& target, const std::string& case_name) {
  const ConfigSums& c = sums.cfg[k];
  const LawShape& shape = sums.shape;
  Problem pb;
  pb.s = &c.s;
  pb.alpha = shape.alpha;
  pb.beta = shape.beta;
  pb.target = target;
  pb.Sa = slice(c, k, 0);
  pb.Sb = slice(c, k, 1);
  pb.SL = slice(c, k, 2);
  pb.P.assign(c.ns(), 0.0);
  for (int o = 0; o < kNumLawClasses; ++o) {
    if (o == k || cur[o].A == 0) continue;
    const LawCoeffs co = coeffs(cur[o], shape);
    const auto a = slice(c, o, 0), b = slice(c, o, 1), l = slice(c, o, 2);
    for (int i = 0; i < c.ns(); ++i) pb.P[i] += co.a_alpha * a[i] - co.a_beta * b[i] + co.B * l[i];
    pb.hasP = true;
  }
  const std::string where = fmt::format("case {}, class {}", case_name, kLawClassNames[k]);
  if (c.pairs_at_lo[k] == 0)
    throw CalibrationError(where + ": no sphere pairs of this class interact in its configuration");
  if (target.r0 <= c.s.front() * 1.5 || target.r0 >= c.s.back())
    throw CalibrationError(fmt::format("{}: r0 = {} um outside the calibration grid ({}, {}) um", where, target.r0,
                                       1.5 * c.s.front(), c.s.back()));

  // Scan ell, bounded: the law needs ell <= cutoff (and a repulsive core inside r0).
  const double lo = 0.3 * target.r0, hi = std::min(4.0 * target.r0, shape.cutoff);
  const int nscan = 28;
  std::vector<double> ells, h;
  std::vector<std::string> whys;
  double rmin = 1e300, rmax = -1e300;
  for (int q = 0; q < nscan; ++q) {
    const double ell = lo * std::pow(hi / lo, static_cast<double>(q) / (nscan - 1));
    const Problem::AtEll a = pb.at_ell(ell);
    if (std::getenv("CLAYDEM_CALIB_DEBUG"))
      fmt::print(stderr, "{} ell {:.6g}: ok {} A {:.6g} B {:.6g} r0 {:.6g} FA {:.6g} FR {:.6g} {}\n", where, ell, a.ok, a.A,
                 a.B, a.f.r0, a.f.F_A, a.f.F_R, a.why);
    ells.push_back(ell);
    h.push_back(a.ok ? a.f.r0 - target.r0 : kNaN);
    whys.push_back(a.ok ? "" : a.why);
    if (a.ok) {
      rmin = std::min(rmin, a.f.r0);
      rmax = std::max(rmax, a.f.r0);
    }
  }
  // The bracket closest to the geometric start ell ~ 1.25 r0 (r0 ~ 0.8 ell for a smeared LJ well).
  int best = -1;
  for (int q = 0; q + 1 < nscan; ++q) {
    if (!std::isfinite(h[q]) || !std::isfinite(h[q + 1])) continue;
    if ((h[q] > 0) == (h[q + 1] > 0)) continue;
    if (best < 0 || std::fabs(std::log(ells[q] / (1.25 * target.r0))) < std::fabs(std::log(ells[best] / (1.25 * target.r0))))
      best = q;
  }
  if (best < 0) {
    std::string reason;
    for (const auto& w : whys)
      if (!w.empty()) reason = w;
    if (rmin > rmax)
      throw CalibrationError(fmt::format("{}: targets r0 = {} um, F_A = {} nN, F_R = {} nN cannot be met for any ell in "
                                         "[{:.4g}, {:.4g}] um ({})",
                                         where, target.r0, target.F_A, target.F_R, lo, hi, reason));
    throw CalibrationError(fmt::format(
        "{}: r0 = {} um cannot be reached with F_A = {} nN, F_R = {} nN: for ell in [{:.4g}, {:.4g}] um the "
        "equilibrium only spans [{:.4g}, {:.4g}] um{}",
        where, target.r0, target.F_A, target.F_R, lo, hi, rmin, rmax, reason.empty() ? "" : " (elsewhere: " + reason + ")"));
  }
  auto f = [&](double lnell) {
    const Problem::AtEll a = pb.at_ell(std::exp(lnell));
    return a.ok ? a.f.r0 - target.r0 : 1e300;
  };
  const double lnell = solve_bracket(f, std::log(ells[best]), std::log(ells[best + 1]), h[best], h[best + 1], 1e-12);
  const double ell = std::exp(lnell);
  const Problem::AtEll a = pb.at_ell(ell);
  if (!a.ok) throw CalibrationError(where + ": fit failed at the solution (" + a.why + ")");
  return LawClassParams{a.A, a.B, ell};
}

// Exact refinement on the direct mean force.
CurveFeatures exact_features(const ConfigSums& c, const LawTable& law, const CurveFeatures& g) {
  CurveFeatures e = g;
  const double h = c.s[1] - c.s[0];
  auto F = [&](double s) { return mean_force(c, law, s); };
  // r0: bisection in the grid cell around the grid estimate (widened until the sign changes).
  double a = std::max(c.s.front(), g.r0 - h), b = std::min(c.s.back(), g.r0 + h);
  double fa = F(a), fb = F(b);
  for (int k = 0; k < 8 && !(fa > 0 && fb < 0); ++k) {
    a = std::max(c.s.front(), a - h);
    b = std::min(c.s.back(), b + h);
    fa = F(a);
    fb = F(b);
  }
  if (fa > 0 && fb < 0) {
    for (int k = 0; k < 40; ++k) {
      const double m = 0.5 * (a + b);
      (F(m) > 0 ? a : b) = m;
    }
    e.r0 = 0.5 * (a + b);
  }
  auto golden = [&](double lo, double hi, double sign, double& xs, double& fs) {
    const double gr = 0.5 * (std::sqrt(5.0) - 1);
    double x1 = hi - gr * (hi - lo), x2 = lo + gr * (hi - lo);
    double f1 = sign * F(x1), f2 = sign * F(x2);
    for (int k = 0; k < 30; ++k) {
      if (f1 < f2) {
        hi = x2; x2 = x1; f2 = f1; x1 = hi - gr * (hi - lo); f1 = sign * F(x1);
      } else {
        lo = x1; x1 = x2; f1 = f2; x2 = lo + gr * (hi - lo); f2 = sign * F(x2);
      }
    }
    xs = 0.5 * (lo + hi);
    fs = F(xs);
  };
  golden(std::max(c.s.front(), g.s_A - 1.5 * h), std::min(c.s.back(), g.s_A + 1.5 * h), 1.0, e.s_A, e.F_A);
  if (g.s_R > g.s_A + 2 * h && g.s_R < c.s.back() - 2 * h)
    golden(g.s_R - 1.5 * h, g.s_R + 1.5 * h, -1.0, e.s_R, e.F_R);
  return e;
}

}  // namespace

CurveFeatures curve_features(const std::vector<double>& s, const std::vector<double>& F) {
  CurveFeatures f;
  const int n = static_cast<int>(F.size());
  if (n < 3) {
    f.why = "grid too short";
    return f;
  }
  if (!(F[0] > 0)) {
    f.why = "not repulsive at the smallest separation of the grid";
    return f;
  }
  // Features must lie well inside the law's range: near the cutoff the curve is shaped by pairs dropping
  // out (force steps of F(cutoff)), not by the law, and a "well" there is an artefact of the truncation.
  const double s_lim = 0.8 * s.back();
  int i = 1;
  while (i < n && F[i] >= 0) ++i;
  if (i == n || s[i] > s_lim) {
    f.why = "no attractive well (repulsive up to the cutoff region)";
    return f;
  }
  f.r0 = s[i - 1] + (s[i] - s[i - 1]) * F[i - 1] / (F[i - 1] - F[i]);
  auto parabola = [&](int j, double& xs, double& ys) {
    // Only a strict interior extremum is refined (not a step where pairs leave the cutoff).
    const bool strict = j > 0 && j < n - 1 &&
                        ((F[j] < F[j - 1] && F[j] < F[j + 1]) || (F[j] > F[j - 1] && F[j] > F[j + 1]));
    if (!strict) {
      xs = s[j];
      ys = F[j];
      return;
    }
    const double y0 = F[j - 1], y1 = F[j], y2 = F[j + 1], den = y0 - 2 * y1 + y2;
    if (den == 0) {
      xs = s[j];
      ys = y1;
      return;
    }
    const double t = 0.5 * (y0 - y2) / den;
    xs = s[j] + t * (s[j + 1] - s[j]);
    ys = y1 - 0.25 * (y0 - y2) * t;
  };
  int iA = i;
  for (int j = i; j < n; ++j)
    if (F[j] < F[iA]) iA = j;
  if (iA >= n - 2 || s[iA] > s_lim) {
    f.why = "attractive minimum only in the cutoff region";
    return f;
  }
  parabola(iA, f.s_A, f.F_A);
  int iR = iA + 1;
  for (int j = iA + 1; j < n; ++j)
    if (F[j] > F[iR]) iR = j;
  parabola(iR, f.s_R, f.F_R);
  f.ok = true;
  return f;
}

LawTable CaseResult::law() const {
  LawTable t;
  t.shape = shape;
  for (int k = 0; k < kNumLawClasses; ++k) t.cls[k] = make_coeffs(cls[k].params, shape);
  return t;
}

CaseResult fit_case(const Sums& sums, const CaseTargets& targets) {
  validate_targets(targets, sums.shape);
  CaseResult res;
  res.targets = targets;
  res.shape = sums.shape;
  std::array<LawClassParams, kNumLawClasses> cur{};
  const int order[kNumLawClasses] = {2, 1, 0, 4, 3};  // EE, EF, FF, EW, FW
  for (int sweep = 1; sweep <= 8; ++sweep) {
    double change = 0;
    for (int k : order) {
      const LawClassParams p = fit_class(sums, k, cur, targets.cls[k], targets.name);
      if (cur[k].A > 0)
        change = std::max({change, std::fabs(p.A / cur[k].A - 1), std::fabs(p.ell / cur[k].ell - 1),
                           p.B > 0 ? std::fabs(p.B / cur[k].B - 1) : 0.0});
      else
        change = 1;
      cur[k] = p;
    }
    res.sweeps = sweep;
    if (change < 1e-11) break;
  }
  for (int k = 0; k < kNumLawClasses; ++k) {
    res.cls[k].params = cur[k];
    res.cls[k].target = targets.cls[k];
  }
  const LawTable law = res.law();
  for (int k = 0; k < kNumLawClasses; ++k) {
    const ConfigSums& c = sums.cfg[k];
    const Curve cv = class_curve(c, law);
    const CurveFeatures g = curve_features(cv.s, cv.mean);
    if (!g.ok) throw CalibrationError(fmt::format("case {}, class {}: fitted curve has no features ({})", targets.name,
                                                  kLawClassNames[k], g.why));
    ClassResult& cr = res.cls[k];
    cr.achieved = exact_features(c, law, g);
    double m = 0, m2 = 0, mn = 1e300, mx = -1e300, r = 0, r2 = 0;
    const int ns = c.nsamples();
    for (int j = 0; j < ns; ++j) {
      const double v = sample_force(c, j, law, cr.achieved.s_A);
      const double w = sample_force(c, j, law, cr.achieved.r0);
      m += v; m2 += v * v; mn = std::min(mn, v); mx = std::max(mx, v);
      r += w; r2 += w * w;
    }
    m /= ns;
    r /= ns;
    const double d = ns > 1 ? static_cast<double>(ns) / (ns - 1) : 0.0;
    cr.spread_at_min = std::sqrt(std::max(0.0, (m2 / ns - m * m) * d));
    cr.spread_r0 = std::sqrt(std::max(0.0, (r2 / ns - r * r) * d));
    cr.spread_range = mx - mn;
  }
  return res;
}

Curve class_curve(const ConfigSums& c, const LawTable& law) {
  Curve cv;
  cv.s = c.s;
  const int ns = c.ns(), nsmp = c.nsamples();
  cv.mean.assign(ns, 0);
  cv.std.assign(ns, 0);
  cv.min.assign(ns, 1e300);
  cv.max.assign(ns, -1e300);
  std::vector<double> m2(ns, 0);
  for (int j = 0; j < nsmp; ++j)
    for (int i = 0; i < ns; ++i) {
      double f = 0;
      const double* p = &c.per[(static_cast<size_t>(j) * ns + i) * kNumLawClasses * kTerms];
      for (int k = 0; k < kNumLawClasses; ++k)
        f += law.cls[k].a_alpha * p[k * kTerms] - law.cls[k].a_beta * p[k * kTerms + 1] + law.cls[k].B * p[k * kTerms + 2];
      cv.mean[i] += f;
      m2[i] += f * f;
      cv.min[i] = std::min(cv.min[i], f);
      cv.max[i] = std::max(cv.max[i], f);
    }
  for (int i = 0; i < ns; ++i) {
    cv.mean[i] /= nsmp;
    const double var = m2[i] / nsmp - cv.mean[i] * cv.mean[i];
    cv.std[i] = nsmp > 1 ? std::sqrt(std::max(0.0, var * nsmp / (nsmp - 1))) : 0.0;
  }
  return cv;
}

}  // namespace claydem::calib
