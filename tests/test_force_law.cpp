#include <gtest/gtest.h>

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
