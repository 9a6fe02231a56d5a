// The sphere-sphere (and sphere-wall) interaction law, paper Eq. (1), written once for every backend.
//
//   F(r) = A[(r/l)^-alpha - (r/l)^-beta] + B(1 - L(r)),  L(r) = 1/(1 + exp(-k(r - r_L)))
//
// r is the surface separation (centre distance minus both radii), F > 0 is repulsion. The first term is
// evaluated as a_alpha r^-alpha - a_beta r^-beta with a_alpha = A l^alpha, a_beta = A l^beta, which needs no
// pow() for integer exponents. Beyond the cutoff there is no force. Below r_min the separation is clamped:
// the law is singular at r = 0 and a pair that gets that close has already diverged; clamping keeps the
// force finite (and huge) instead of producing NaN. A clamped force alone trips no check: the backends count
// clamped evaluations in StepReport::clamped_pairs and the run driver stops on any (host/stages/guards.hpp);
// until a backend fills that count, the driver catches a clamp only through what it causes (a platelet moving
// more than half the FF equilibrium gap per step, energy growth without work, a platelet leaving the container).
#pragma once
#include <cmath>

#include "claydem/hd.hpp"

namespace claydem {

enum class LawClass : int { FF = 0, EF = 1, EE = 2, FW = 3, EW = 4 };
constexpr int kNumLawClasses = 5;
constexpr const char* kLawClassNames[kNumLawClasses] = {"FF", "EF", "EE", "FW", "EW"};

enum SphereKind : unsigned char { kFace = 0, kEdge = 1 };

// Parameters of one class as the user states them.
struct LawClassParams {
  double A = 0;    // nN, strength of the Lennard-Jones-like term
  double B = 0;    // nN, height of the logistic long-range repulsion (0: none)
  double ell = 0;  // um, length scale: zero of the first term
};

// Shared shape parameters (the paper uses the same for every class).
struct LawShape {
  int alpha = 6;
  int beta = 5;
  double k = 1000.0;        // 1/um, logistic steepness
  double r_logistic = 0.004;  // um, logistic centre
  double cutoff = 0.010;    // um, no force beyond this surface separation
  double r_min = 2.0e-4;    // um, separation clamp (see above)
};

// The per-class coefficients in the form the kernels use.
struct LawCoeffs {
  double a_alpha;  // A l^alpha
  double a_beta;   // A l^beta
  double B;
};

struct LawTable {
  LawShape shape;
  LawCoeffs cls[kNumLawClasses];
};

inline LawCoeffs make_coeffs(const LawClassParams& p, const LawShape& s) {
  return LawCoeffs{p.A * std::pow(p.ell, s.alpha), p.A * std::pow(p.ell, s.beta), p.B};
}

CLAYDEM_HD int pair_class(int kind_a, int kind_b) {
  // FF when both are face spheres, EE when both are edge spheres, otherwise EF.
  return kind_a + kind_b == 0 ? 0 : (kind_a + kind_b == 2 ? 2 : 1);
}
CLAYDEM_HD int wall_class(int kind) { return kind == kFace ? 3 : 4; }

CLAYDEM_HD double ipow(double x, int n) {
  double r = 1.0;
  for (int i = 0; i < n; ++i) r *= x;
  return r;
}

// The law's basis terms at separation r (clamped at r_min): F = a_alpha*inv_alpha - a_beta*inv_beta + B*hump.
// Calibration fits the coefficients from sums of exactly these terms, so they are defined once, here.
CLAYDEM_HD double clamp_separation(const LawShape& s, double r) { return r < s.r_min ? s.r_min : r; }
CLAYDEM_HD void law_inverse_powers(const LawShape& s, double r_clamped, double& inv_alpha, double& inv_beta) {
  const double inv = 1.0 / r_clamped;
  inv_beta = ipow(inv, s.beta);
  inv_alpha = inv_beta * ipow(inv, s.alpha - s.beta);
}
CLAYDEM_HD double law_hump(const LawShape& s, double r_clamped) {
  return 1.0 / (1.0 + exp(s.k * (r_clamped - s.r_logistic)));  // 1 - L(r)
}

// Force (nN) at surface separation r (um). Caller guarantees r < cutoff.
CLAYDEM_HD double law_force(const LawCoeffs& c, const LawShape& s, double r) {
  r = clamp_separation(s, r);
  double inv_alpha, inv_beta;
  law_inverse_powers(s, r, inv_alpha, inv_beta);
  double f = c.a_alpha * inv_alpha - c.a_beta * inv_beta;
  if (c.B != 0.0) f += c.B * law_hump(s, r);
  return f;
}

// The same law for alpha = 6, beta = 5 (the paper's exponents, every shipped case's), with the exponents
// fixed at compile time so the pair loops need no power loops; Logistic: B != 0 for some class. The kernels
// pick it when the case's exponents are 6 and 5; it agrees with law_force to rounding.
template <bool Logistic>
CLAYDEM_HD double law_force_65(double a_alpha, double a_beta, double B, const LawShape& s, double r) {
  r = clamp_separation(s, r);
  const double inv = 1.0 / r;
  const double inv2 = inv * inv;
  const double inv5 = inv2 * inv2 * inv;
  double f = a_alpha * (inv5 * inv) - a_beta * inv5;
  if (Logistic) f += B / (1.0 + exp(s.k * (r - s.r_logistic)));
  return f;
}

// Which form of the law the pair kernels compile for a table: law_force_65 when the exponents are 6 and 5,
// with the logistic term only when some platelet-platelet class (FF, EF, EE) has B != 0; law_force otherwise.
enum class LawForm : int { General = 0, Fixed65 = 1, Fixed65Logistic = 2 };
inline LawForm law_form(const LawTable& t) {
  if (t.shape.alpha != 6 || t.shape.beta != 5) return LawForm::General;
  const bool logistic = t.cls[0].B != 0.0 || t.cls[1].B != 0.0 || t.cls[2].B != 0.0;
  return logistic ? LawForm::Fixed65Logistic : LawForm::Fixed65;
}

// Stable log(1 + exp(x)).
CLAYDEM_HD double softplus(double x) { return x > 0 ? x + log1p(exp(-x)) : log1p(exp(x)); }

// Antiderivative G of F (so dG/dr = F), without the clamp.
CLAYDEM_HD double law_antiderivative(const LawCoeffs& c, const LawShape& s, double r) {
  double g = -c.a_alpha / ((s.alpha - 1) * ipow(r, s.alpha - 1)) +
             c.a_beta / ((s.beta - 1) * ipow(r, s.beta - 1));
  if (c.B != 0.0) {
    const double x = r - s.r_logistic;
    g += c.B * (x - softplus(s.k * x) / s.k);  // d/dr: 1 - L(r)
  }
  return g;
}

// Potential energy (fJ) U(r) = integral of F from r to the cutoff: zero at the cutoff and continuous there,
// so the only effect of the hard cutoff on energy conservation is the small force step F(cutoff).
CLAYDEM_HD double law_energy(const LawCoeffs& c, const LawShape& s, double r) {
  if (r >= s.cutoff) return 0.0;
  if (r < s.r_min) {
    // Clamped region: constant force F(r_min).
    return law_antiderivative(c, s, s.cutoff) - law_antiderivative(c, s, s.r_min) +
           law_force(c, s, s.r_min) * (s.r_min - r);
  }
  return law_antiderivative(c, s, s.cutoff) - law_antiderivative(c, s, r);
}

// -dF/dr (nN/um), the stiffness, used for the time-step estimate.
CLAYDEM_HD double law_stiffness(const LawCoeffs& c, const LawShape& s, double r) {
  r = r < s.r_min ? s.r_min : r;
  double kst = s.alpha * c.a_alpha / ipow(r, s.alpha + 1) - s.beta * c.a_beta / ipow(r, s.beta + 1);
  if (c.B != 0.0) {
    const double e = exp(s.k * (r - s.r_logistic));
    kst += c.B * s.k * e / ((1.0 + e) * (1.0 + e));
  }
  return kst;
}

}  // namespace claydem
