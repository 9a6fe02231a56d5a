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

// ---- The law as one policy -----------------------------------------------------------------------------------
// A law is (1) its per-class coefficients in the form the kernels use (LawCoeffsT), (2) the table that selects
// them by class (LawTableT: pair_table() / pair_coeffs() for sphere-sphere classes, wall_coeffs() for sphere-wall
// ones), and
// (3) one templated evaluation, law_force_t<Form>(coeffs, shape, r), for any precision (Real = double on the CPU
// and the GPU, float for the GPU's mixed precision) and any compiled form (LawForm). The CPU loops, the GPU kernels
// and the calibration basis (law_inverse_powers, law_hump) all use these; a new law is a new coefficient form,
// its evaluation here, and its reader (read_law in host/case.cpp).

// Shared shape parameters (the paper uses the same for every class).
template <class Real>
struct LawShapeT {
  int alpha = 6;
  int beta = 5;
  Real k = Real(1000.0);          // 1/um, logistic steepness
  Real r_logistic = Real(0.004);  // um, logistic centre
  Real cutoff = Real(0.010);      // um, no force beyond this surface separation
  Real r_min = Real(2.0e-4);      // um, separation clamp (see above)
};
using LawShape = LawShapeT<double>;

// The per-class coefficients in the form the kernels use.
template <class Real>
struct LawCoeffsT {
  Real a_alpha;  // A l^alpha
  Real a_beta;   // A l^beta
  Real B;
};
using LawCoeffs = LawCoeffsT<double>;

CLAYDEM_HD int pair_class(int kind_a, int kind_b) {
  // FF when both are face spheres, EE when both are edge spheres, otherwise EF.
  return kind_a + kind_b == 0 ? 0 : (kind_a + kind_b == 2 ? 2 : 1);
}
CLAYDEM_HD int wall_class(int kind) { return kind == kFace ? 3 : 4; }

// The coefficients of the three sphere-sphere classes (pair_class: 0 FF, 1 EF, 2 EE) as values, selected by
// value: no indexed load, so a vector loop if-converts the selection (the CPU pair kernel keeps this in a local
// before its loop) and a GPU thread reads no local array.
template <class Real>
CLAYDEM_HD Real select_pair_class(int c, Real ff, Real ef, Real ee) { return c == 0 ? ff : (c == 1 ? ef : ee); }
template <class Real>
struct PairCoeffsT {
  LawCoeffsT<Real> ff, ef, ee;
  CLAYDEM_HD LawCoeffsT<Real> select(int c) const {
    return {select_pair_class(c, ff.a_alpha, ef.a_alpha, ee.a_alpha), select_pair_class(c, ff.a_beta, ef.a_beta, ee.a_beta),
            select_pair_class(c, ff.B, ef.B, ee.B)};
  }
};

template <class Real>
struct LawTableT {
  LawShapeT<Real> shape;
  LawCoeffsT<Real> cls[kNumLawClasses];
  CLAYDEM_HD PairCoeffsT<Real> pair_table() const { return {cls[0], cls[1], cls[2]}; }
  // The coefficients of a sphere-sphere class, selected by value (PairCoeffsT::select).
  CLAYDEM_HD LawCoeffsT<Real> pair_coeffs(int c) const { return pair_table().select(c); }
  // The coefficients of the sphere-wall class of a sphere of this kind (FW, EW).
  CLAYDEM_HD const LawCoeffsT<Real>& wall_coeffs(int kind) const { return cls[wall_class(kind)]; }
};
using LawTable = LawTableT<double>;

// The table in another precision (the GPU's mixed mode: float).
template <class Real>
LawTableT<Real> law_table_as(const LawTable& t) {
  LawTableT<Real> r;
  r.shape.alpha = t.shape.alpha;
  r.shape.beta = t.shape.beta;
  r.shape.k = static_cast<Real>(t.shape.k);
  r.shape.r_logistic = static_cast<Real>(t.shape.r_logistic);
  r.shape.cutoff = static_cast<Real>(t.shape.cutoff);
  r.shape.r_min = static_cast<Real>(t.shape.r_min);
  for (int k = 0; k < kNumLawClasses; ++k)
    r.cls[k] = {static_cast<Real>(t.cls[k].a_alpha), static_cast<Real>(t.cls[k].a_beta), static_cast<Real>(t.cls[k].B)};
  return r;
}

inline LawCoeffs make_coeffs(const LawClassParams& p, const LawShape& s) {
  return LawCoeffs{p.A * std::pow(p.ell, s.alpha), p.A * std::pow(p.ell, s.beta), p.B};
}

template <class Real>
CLAYDEM_HD Real ipow(Real x, int n) {
  Real r = Real(1);
  for (int i = 0; i < n; ++i) r *= x;
  return r;
}

// exp(x) in double without a call or a branch, so that the CPU pair loops vectorise it: glibc's exp is called
// lane by lane from a vectorised loop (a profile of a reduced-size loading run on the CPU: 18 % of the time in
// libm). x = n ln2 + r with |r| <= ln2/2 (n by the round-to-nearest shifter trick, ln2 in two parts so that r is
// exact), exp(r) by its Taylor polynomial of degree 13 (truncation < 1e-17 relative), times 2^n built in the
// exponent bits. x is clamped to [-708, 709] so 2^n stays a normal double: below, exp(x) < 3.31e-308 is returned
// as that; above, 8.2e307 instead of more (the law only ever adds 1 to it and divides). Within 2 ulp of exp
// (tests/test_force_law.cpp `LawExpMatchesExp`).
inline double exp_branch_free(double x) {
  x = x < -708.0 ? -708.0 : (x > 709.0 ? 709.0 : x);
  constexpr double kLog2e = 1.4426950408889634, kLn2Hi = 6.93147180369123816490e-01,
                   kLn2Lo = 1.90821492927058770002e-10, kShifter = 6755399441055744.0;  // 1.5 * 2^52
  const double t = x * kLog2e + kShifter;
  const double n = t - kShifter;  // round(x / ln2), an integer in [-1022, 1023]
  const double r = (x - n * kLn2Hi) - n * kLn2Lo;
  double p = 1.0 / 6227020800.0;  // 1/13!
  p = p * r + 1.0 / 479001600.0;
  p = p * r + 1.0 / 39916800.0;
  p = p * r + 1.0 / 3628800.0;
  p = p * r + 1.0 / 362880.0;
  p = p * r + 1.0 / 40320.0;
  p = p * r + 1.0 / 5040.0;
  p = p * r + 1.0 / 720.0;
  p = p * r + 1.0 / 120.0;
  p = p * r + 1.0 / 24.0;
  p = p * r + 1.0 / 6.0;
  p = p * r + 0.5;
  p = p * r + 1.0;
  p = p * r + 1.0;
  // 2^n: the shifter's bit pattern holds n in its low bits (t = 1.5 * 2^52 + n exactly).
  long long tb, sb;
  __builtin_memcpy(&tb, &t, sizeof tb);
  __builtin_memcpy(&sb, &kShifter, sizeof sb);
  const long long bits = (tb - sb + 1023) << 52;
  double scale;
  __builtin_memcpy(&scale, &bits, sizeof scale);
  return p * scale;
}

// exp in the evaluation's precision: the GPU's own exp (double) and fast single-precision exponential (float) in
// device code; on the host the branch-free exp above.
CLAYDEM_HD double law_exp(double x) {
#if defined(__CUDA_ARCH__) || defined(__HIP_DEVICE_COMPILE__)
  return exp(x);
#else
  return exp_branch_free(x);
#endif
}
CLAYDEM_HD float law_exp(float x) {
#if defined(__CUDA_ARCH__) || defined(__HIP_DEVICE_COMPILE__)
  return __expf(x);
#else
  return std::exp(x);
#endif
}

// The law's basis terms at separation r (clamped at r_min): F = a_alpha*inv_alpha - a_beta*inv_beta + B*hump.
// Calibration fits the coefficients from sums of exactly these terms, so they are defined once, here.
template <class Real>
CLAYDEM_HD Real clamp_separation(const LawShapeT<Real>& s, Real r) { return r < s.r_min ? s.r_min : r; }
template <class Real>
CLAYDEM_HD void law_inverse_powers(const LawShapeT<Real>& s, Real r_clamped, Real& inv_alpha, Real& inv_beta) {
  const Real inv = Real(1) / r_clamped;
  inv_beta = ipow(inv, s.beta);
  inv_alpha = inv_beta * ipow(inv, s.alpha - s.beta);
}
template <class Real>
CLAYDEM_HD Real law_hump(const LawShapeT<Real>& s, Real r_clamped) {
  return Real(1) / (Real(1) + law_exp(s.k * (r_clamped - s.r_logistic)));  // 1 - L(r)
}

// Which form of the law the kernels compile: law_force_t for any exponents (General), or with alpha = 6, beta = 5
// fixed at compile time (the paper's exponents, every shipped case's) so the pair loops need no power loops;
// Fixed65Logistic: some platelet-platelet class (FF, EF, EE) has B != 0. They agree to rounding.
enum class LawForm : int { General = 0, Fixed65 = 1, Fixed65Logistic = 2 };

// The law's force (nN) at surface separation r (um), in the form Form. Caller guarantees r < cutoff.
template <LawForm Form, class Real>
CLAYDEM_HD Real law_force_t(const LawCoeffsT<Real>& c, const LawShapeT<Real>& s, Real r) {
  r = clamp_separation(s, r);
  if constexpr (Form == LawForm::General) {
    Real inv_alpha, inv_beta;
    law_inverse_powers(s, r, inv_alpha, inv_beta);
    Real f = c.a_alpha * inv_alpha - c.a_beta * inv_beta;
    if (c.B != Real(0)) f += c.B * law_hump(s, r);
    return f;
  } else {
    const Real inv = Real(1) / r;
    const Real inv2 = inv * inv;
    const Real inv5 = inv2 * inv2 * inv;
    Real f = c.a_alpha * (inv5 * inv) - c.a_beta * inv5;
    if constexpr (Form == LawForm::Fixed65Logistic) f += c.B / (Real(1) + law_exp(s.k * (r - s.r_logistic)));
    return f;
  }
}

// Force (nN) at surface separation r (um), any exponents. Caller guarantees r < cutoff.
CLAYDEM_HD double law_force(const LawCoeffs& c, const LawShape& s, double r) {
  return law_force_t<LawForm::General>(c, s, r);
}

// The same law for alpha = 6, beta = 5 with the exponents fixed at compile time; Logistic: B != 0 for some class.
template <bool Logistic>
CLAYDEM_HD double law_force_65(double a_alpha, double a_beta, double B, const LawShape& s, double r) {
  return law_force_t<Logistic ? LawForm::Fixed65Logistic : LawForm::Fixed65>(LawCoeffs{a_alpha, a_beta, B}, s, r);
}

// The form the kernels compile for a table: Fixed65 / Fixed65Logistic when the exponents are 6 and 5 (the
// logistic term only when some platelet-platelet class has B != 0), General otherwise.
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
