// The shear scene's friction coefficient (docs/CALIBRATION.md, "Shear scene"): its stated definition (peak
// tangential resistance over the normal load, averaged over the relative rotations; mean coefficient = the
// work of F_t along the path / distance / N, averaged over the rotations) recomputed from the paths, and its stated range: at
// N = |F_A| (the comparable load the doc names) the peak coefficient of case B lies in the paper's 0.03-0.05.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "calibration/calibration.hpp"
#include "case.hpp"
#include "reference_forces.hpp"

using namespace claydem;
using namespace claydem::calib;

TEST(Friction, PeakCoefficientOfCaseBAtTheAdhesionLoadIsInThePapersRange) {
  const PlateletTemplate t = make_hexagonal_platelet(TemplateParams{});
  const auto params = read_fragment_params(std::string(CLAYDEM_SOURCE_DIR) + "/cases/paper/laws/B.toml");
  LawTable law;
  for (int k = 0; k < kNumLawClasses; ++k) law.cls[k] = make_coeffs(params[k], law.shape);
  ShearOptions o;
  o.load = std::fabs(paper_targets("B").cls[0].F_A);  // 10 nN
  ASSERT_EQ(o.load, 10.0);
  o.distance = 0.1;
  o.steps = 50;  // 2 nm apart (the doc's figure used 100 steps, 1 nm)
  const ShearResult r = shear_scene(t, law, o);
  ASSERT_EQ(r.paths.size(), o.angles.size());
  double mean_sum = 0, peak_sum = 0;
  for (const auto& p : r.paths) {
    ASSERT_EQ(p.Ft.size(), static_cast<size_t>(o.steps + 1));
    double peak = -INFINITY, work = 0;
    for (size_t i = 0; i < p.Ft.size(); ++i) {
      peak = std::max(peak, p.Ft[i]);
      if (i > 0) work += 0.5 * (p.Ft[i] + p.Ft[i - 1]) * (p.x[i] - p.x[i - 1]);  // trapezoid
    }
    mean_sum += work / o.distance / o.load;
    EXPECT_DOUBLE_EQ(p.max_Ft, peak);
    peak_sum += peak / o.load;
    // The slid platelet travels the stated distance along x.
    EXPECT_NEAR(p.x.back() - p.x.front(), o.distance, 1e-12);
  }
  EXPECT_NEAR(r.mu_mean, mean_sum / r.paths.size(), 1e-12);
  EXPECT_NEAR(r.mu_peak, peak_sum / r.paths.size(), 1e-12);
  EXPECT_GE(r.mu_peak, 0.03);
  EXPECT_LE(r.mu_peak, 0.05);
  // A conservative landscape: the mean resistance over a path is far below its peak (doc: < 0.01).
  EXPECT_LT(std::fabs(r.mu_mean), 0.01);
  RecordProperty("mu_peak", std::to_string(r.mu_peak));
  RecordProperty("mu_mean", std::to_string(r.mu_mean));
}
