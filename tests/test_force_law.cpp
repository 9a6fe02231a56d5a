#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "claydem/force_law.hpp"

using namespace claydem;

namespace {
LawShape shape() { return LawShape{}; }
}

TEST(ForceLaw, MatchesHandComputedValues) {
  const LawShape s = shape();
  LawClassParams p{2.0, 0.5, 0.003};
  const LawCoeffs c = make_coeffs(p, s);
  const double r = 0.0025;
  const double x = r / p.ell;
  const double expected = p.A * (std::pow(x, -6) - std::pow(x, -5)) + p.B * (1.0 - 1.0 / (1.0 + std::exp(-s.k * (r - s.r_logistic))));
  EXPECT_NEAR(law_force(c, s, r), expected, 1e-12 * std::fabs(expected));
  // Zero of the Lennard-Jones-like term at r = ell when B = 0.
  const LawCoeffs c0 = make_coeffs({2.0, 0.0, 0.003}, s);
  EXPECT_NEAR(law_force(c0, s, 0.003), 0.0, 1e-12);
  EXPECT_GT(law_force(c0, s, 0.0029), 0.0);  // repulsive inside
  EXPECT_LT(law_force(c0, s, 0.0031), 0.0);  // attractive outside
}

TEST(ForceLaw, ForceIsMinusDerivativeOfEnergy) {
  const LawShape s = shape();
  const LawCoeffs c = make_coeffs({3.0, 0.7, 0.0028}, s);
  for (double r = 0.0012; r < 0.0095; r += 0.0007) {
    const double h = 1e-7;
    const double fd = -(law_energy(c, s, r + h) - law_energy(c, s, r - h)) / (2 * h);
    EXPECT_NEAR(law_force(c, s, r), fd, 1e-6 * std::fabs(law_force(c, s, r)) + 1e-9) << "r = " << r;
    const double kd = -(law_force(c, s, r + h) - law_force(c, s, r - h)) / (2 * h);
    EXPECT_NEAR(law_stiffness(c, s, r), kd, 1e-5 * std::fabs(kd) + 1e-6) << "r = " << r;
  }
  EXPECT_EQ(law_energy(c, s, s.cutoff), 0.0);
  EXPECT_EQ(law_energy(c, s, s.cutoff + 1e-3), 0.0);
}

TEST(ForceLaw, ClampKeepsForceFiniteAtContact) {
  const LawShape s = shape();
  const LawCoeffs c = make_coeffs({1.0, 0.0, 0.003}, s);
  EXPECT_TRUE(std::isfinite(law_force(c, s, 0.0)));
  EXPECT_EQ(law_force(c, s, -0.01), law_force(c, s, s.r_min));
  EXPECT_GT(law_force(c, s, 0.0), law_force(c, s, 0.001));
}

TEST(ForceLaw, ClassSelection) {
  EXPECT_EQ(pair_class(kFace, kFace), static_cast<int>(LawClass::FF));
  EXPECT_EQ(pair_class(kFace, kEdge), static_cast<int>(LawClass::EF));
  EXPECT_EQ(pair_class(kEdge, kFace), static_cast<int>(LawClass::EF));
  EXPECT_EQ(pair_class(kEdge, kEdge), static_cast<int>(LawClass::EE));
  EXPECT_EQ(wall_class(kFace), static_cast<int>(LawClass::FW));
  EXPECT_EQ(wall_class(kEdge), static_cast<int>(LawClass::EW));
}

// The host's branch-free exp (the CPU pair loops vectorise it) against the C library's, over the whole range the
// law can reach and at the clamps.
TEST(ForceLaw, LawExpMatchesExp) {
  double worst = 0;
  for (int k = -700000; k <= 700000; ++k) {
    const double x = k * 1e-3 + 1.234567e-5 * (k % 7);  // off the grid of exact multiples of ln2
    const double rel = std::fabs(exp_branch_free(x) / std::exp(x) - 1.0);
    worst = std::max(worst, rel);
  }
  for (double x : {0.0, -0.0, 1e-300, -1e-300, 0.5 * std::log(2.0), -0.5 * std::log(2.0), 1.0, -1.0, 700.0, -700.0})
    worst = std::max(worst, std::fabs(exp_branch_free(x) / std::exp(x) - 1.0));
  EXPECT_LE(worst, 4.5e-16);  // 2 ulp
  EXPECT_EQ(exp_branch_free(0.0), 1.0);
  // Clamped: a normal double below and a finite one above, so 1 / (1 + exp) stays 1 and ~0.
  EXPECT_GT(exp_branch_free(-800.0), 0.0);
  EXPECT_LE(exp_branch_free(-800.0), 3.31e-308);  // exp(-708)
  EXPECT_TRUE(std::isfinite(exp_branch_free(800.0)));
  EXPECT_GE(exp_branch_free(800.0), 8e307);
  EXPECT_EQ(1.0 / (1.0 + exp_branch_free(-800.0)), 1.0);
  EXPECT_LT(1.0 / (1.0 + exp_branch_free(800.0)), 1.3e-308);
  // The law's hump with it against the C library's exp, at the shipped shape.
  const LawShape s = shape();
  for (double r = s.r_min; r < s.cutoff; r += 1e-4) {
    const double ref = 1.0 / (1.0 + std::exp(s.k * (r - s.r_logistic)));
    EXPECT_NEAR(law_hump(s, r), ref, 1e-15 * ref) << "r = " << r;
  }
}

// The compiled 6/5 + logistic form against the general form (powers by loops) over the law's range of r, at the
// paper's steepness and at one whose exponent leaves exp's range beyond the logistic centre: the force stays
// finite and equal to the general form's there.
TEST(ForceLaw, LogisticFormMatchesGeneralForm) {
  for (const double k : {1000.0, 1.0e6}) {
    LawShape s = shape();
    s.k = k;
    const LawCoeffs c = make_coeffs({2.0, 0.5, 0.003}, s);
    double worst = 0;
    for (double r = 1e-4; r < s.cutoff; r += 3.7e-6) {
      const double g = law_force_t<LawForm::General>(c, s, r), f = law_force_t<LawForm::Fixed65Logistic>(c, s, r);
      ASSERT_TRUE(std::isfinite(f)) << "k " << k << ", r " << r;
      // Relative to the size of the terms, as the force crosses zero.
      const double scale = std::fabs(c.a_alpha / std::pow(std::max(r, s.r_min), 6)) + std::fabs(c.B);
      worst = std::max(worst, std::fabs(f - g) / scale);
    }
    EXPECT_LT(worst, 1e-14) << "k " << k;
  }
}
