// Calibration: the pair sums against the brute-force oracle, target validation, the committed fragments
// reproduced from the targets, the scaling of cases C and D, the effect of the jitter on the FF spread, the
// shear scene, and the command line.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>

#include "calibration/calibration.hpp"
#include "case.hpp"
#include "reference_forces.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::calib;

namespace {

const PlateletTemplate& default_template() {
  static const PlateletTemplate t = make_hexagonal_platelet(TemplateParams{});
  return t;
}

// The full procedure's sums (default SampleOptions), computed once for all tests that need them.
const Sums& full_sums() {
  static const Sums s = compute_sums(default_template(), LawShape{}, SampleOptions{});
  return s;
}

std::string law_path(const std::string& id) { return std::string(CLAYDEM_SOURCE_DIR) + "/cases/paper/laws/" + id + ".toml"; }

LawTable table_from(const std::array<LawClassParams, kNumLawClasses>& p) {
  LawTable t;
  for (int k = 0; k < kNumLawClasses; ++k) t.cls[k] = make_coeffs(p[k], t.shape);
  return t;
}

template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(Calibration, PairSumsMatchTheBruteForceOracle) {
  const PlateletTemplate& t = default_template();
  SampleOptions opt;
  opt.samples = {3, 3, 3, 2, 2};
  const Sums sums = compute_sums(t, LawShape{}, opt);
  const LawTable law = table_from(read_fragment_params(law_path("A")));  // every class has B > 0 in A
  for (int cfg = 0; cfg < kNumLawClasses; ++cfg) {
    const ConfigSums& c = sums.cfg[cfg];
    EXPECT_GT(c.pairs_at_lo[cfg], 0) << kLawClassNames[cfg];
    for (int j = 0; j < c.nsamples(); ++j)
      for (int i : {10, 60, 120, 250}) {
        const double s = c.s[i];
        const Sample& smp = c.samples[j];
        double oracle;
        if (c.wall) {
          Wall w;
          w.point = {0, 0, 0};
          w.normal = {0, 0, 1};
          oracle = probe_wall(t, law, smp.xb + s * c.normal, smp.qb, {w}, smp.variant_b).force_on_b.z;
        } else {
          oracle = dot(probe_pair(t, law, smp.xa, smp.qa, smp.xb + s * c.normal, smp.qb, smp.variant_a, smp.variant_b)
                           .force_on_b,
                       c.normal);
        }
        // Direct sum and the grid sums with the law's coefficients.
        EXPECT_NEAR(sample_force(c, j, law, s), oracle, 1e-9 * std::fabs(oracle) + 1e-12);
        const double* p = &c.per[(static_cast<size_t>(j) * c.ns() + i) * kNumLawClasses * kTerms];
        double g = 0;
        for (int k = 0; k < kNumLawClasses; ++k)
          g += law.cls[k].a_alpha * p[k * kTerms] - law.cls[k].a_beta * p[k * kTerms + 1] + law.cls[k].B * p[k * kTerms + 2];
        EXPECT_NEAR(g, oracle, 1e-9 * std::fabs(oracle) + 1e-12) << kLawClassNames[cfg] << " s=" << s;
      }
  }
  // The configurations are pure where the geometry says so: EF, EE and EW contain only their own class.
  for (int cfg : {1, 2, 4})
    for (int k = 0; k < kNumLawClasses; ++k)
      if (k != cfg) EXPECT_EQ(sums.cfg[cfg].pairs_at_lo[k], 0) << kLawClassNames[cfg] << " has " << kLawClassNames[k];
}

TEST(Calibration, CurveFeaturesOfTheSingleSphereLaw) {
  // One pair: B = 0 gives r0 = ell and the minimum at 1.2 ell with depth A (1.2^-6 - 1.2^-5).
  const LawShape sh;
  const LawCoeffs c = make_coeffs({2.0, 0.0, 0.0025}, sh);
  std::vector<double> s, F;
  for (double x = 0.0005; x < 0.011; x += 2.5e-5) {
    s.push_back(x);
    F.push_back(x < sh.cutoff ? law_force(c, sh, x) : 0.0);
  }
  const CurveFeatures f = curve_features(s, F);
  ASSERT_TRUE(f.ok) << f.why;
  EXPECT_NEAR(f.r0, 0.0025, 1e-7);
  EXPECT_NEAR(f.s_A, 0.003, 2e-6);
  EXPECT_NEAR(f.F_A, 2.0 * (std::pow(1.2, -6) - std::pow(1.2, -5)), 1e-5);
  EXPECT_LE(f.F_R, 1e-12);
}

TEST(Calibration, PaperTargetsFollowTable1) {
  const CaseTargets b = paper_targets("B");
  EXPECT_EQ(b.cls[0].F_A, -10);
  EXPECT_EQ(b.cls[0].F_R, 1);
  EXPECT_EQ(b.cls[1].F_R, 0);
  EXPECT_EQ(b.cls[2].F_R, 0.05);
  EXPECT_EQ(b.cls[3].F_A, b.cls[0].F_A);  // FW like FF
  EXPECT_EQ(b.cls[4].F_A, b.cls[1].F_A);  // EW like EF
  EXPECT_EQ(paper_targets("F").cls[0].F_R, 50);
  EXPECT_NE(error_of([] { paper_targets("G"); }).find("A, B, C, D, E, F"), std::string::npos);
}

TEST(Calibration, MalformedTargetsAreRejectedWithTheRule) {
  const LawShape sh;
  auto with = [](int k, double r0, double fa, double fr) {
    CaseTargets t = paper_targets("B");
    t.cls[k] = {r0, fa, fr};
    return t;
  };
  EXPECT_NE(error_of([&] { validate_targets(with(0, 0.002, 0.0, 0), sh); }).find("F_A = 0 nN must be negative"), std::string::npos);
  EXPECT_NE(error_of([&] { validate_targets(with(1, 0.002, 3.0, 0), sh); }).find("class EF: F_A"), std::string::npos);
  EXPECT_NE(error_of([&] { validate_targets(with(2, 0.002, -1, -0.1), sh); }).find("F_R = -0.1 nN must be >= 0"), std::string::npos);
  EXPECT_NE(error_of([&] { validate_targets(with(0, 0.0, -10, 1), sh); }).find("r0 = 0 um must be positive"), std::string::npos);
  EXPECT_NE(error_of([&] { validate_targets(with(0, -0.001, -10, 1), sh); }).find("must be positive"), std::string::npos);
  EXPECT_NE(error_of([&] { validate_targets(with(0, 0.012, -10, 1), sh); }).find("below the law's cutoff"), std::string::npos);
  EXPECT_NE(error_of([&] { validate_targets(with(0, std::nan(""), -10, 1), sh); }).find("finite"), std::string::npos);
  // fit_case validates too.
  EXPECT_THROW(fit_case(full_sums(), with(0, 0.002, 1.0, 0)), CalibrationError);
}

TEST(Calibration, UnreachableTargetsFailClearly) {
  // r0 close to the cutoff: ell would have to exceed the cutoff.
  CaseTargets t = paper_targets("B");
  t.cls[2].r0 = 0.009;
  const std::string e = error_of([&] { fit_case(full_sums(), t); });
  EXPECT_NE(e.find("class EE"), std::string::npos) << e;
  EXPECT_NE(e.find("cannot be"), std::string::npos) << e;
  // Below the calibration grid.
  t = paper_targets("B");
  t.cls[0].r0 = 0.0006;
  EXPECT_NE(error_of([&] { fit_case(full_sums(), t); }).find("outside the calibration grid"), std::string::npos);
}

TEST(Calibration, RefitReproducesTheCommittedFragmentsAndMeetsTheTargets) {
  const Sums& sums = full_sums();
  std::array<CaseResult, 6> res;
  int q = 0;
  for (const std::string& id : paper_case_ids()) {
    const CaseResult r = fit_case(sums, paper_targets(id));
    res[q++] = r;
    const auto committed = read_fragment_params(law_path(id));
    for (int k = 0; k < kNumLawClasses; ++k) {
      const ClassResult& c = r.cls[k];
      const std::string what = "case " + id + " class " + kLawClassNames[k];
      EXPECT_NEAR(c.params.A, committed[k].A, 1e-7 * committed[k].A) << what;
      EXPECT_NEAR(c.params.B, committed[k].B, 1e-7 * committed[k].B + 1e-15) << what;
      EXPECT_NEAR(c.params.ell, committed[k].ell, 1e-7 * committed[k].ell) << what;
      if (c.target.F_R == 0) EXPECT_EQ(c.params.B, 0.0) << what;
      // Acceptance: F_A and F_R within 2% of |F_A|, r0 within 2% (the fit is far tighter).
      const double fa = std::fabs(c.target.F_A);
      EXPECT_NEAR(c.achieved.F_A, c.target.F_A, 0.02 * fa) << what;
      EXPECT_NEAR(c.achieved.F_R, c.target.F_R, 0.02 * fa) << what;
      EXPECT_NEAR(c.achieved.r0, c.target.r0, 0.02 * c.target.r0) << what;
    }
  }
  // C and D are B with A and B scaled by 0.1 and 10 and ell unchanged (the law is linear in A and B).
  const CaseResult &B = res[1], &C = res[2], &D = res[3];
  for (int k = 0; k < kNumLawClasses; ++k) {
    EXPECT_NEAR(C.cls[k].params.A, 0.1 * B.cls[k].params.A, 1e-9 * B.cls[k].params.A);
    EXPECT_NEAR(D.cls[k].params.A, 10 * B.cls[k].params.A, 1e-8 * B.cls[k].params.A);
    EXPECT_NEAR(C.cls[k].params.B, 0.1 * B.cls[k].params.B, 1e-9 * B.cls[k].params.B + 1e-15);
    EXPECT_NEAR(D.cls[k].params.B, 10 * B.cls[k].params.B, 1e-8 * B.cls[k].params.B + 1e-15);
    EXPECT_NEAR(C.cls[k].params.ell, B.cls[k].params.ell, 1e-9 * B.cls[k].params.ell);
    EXPECT_NEAR(D.cls[k].params.ell, B.cls[k].params.ell, 1e-9 * B.cls[k].params.ell);
  }
  // Walls have no orientation dependence at all.
  EXPECT_LT(B.cls[3].spread_at_min, 1e-9);
}

TEST(Calibration, JitterReducesTheFaceToFaceSpread) {
  // The paper's reason for the jitter: with the lattice-aligned template the FF force at the minimum
  // depends more on the relative rotation. Same law (case B), same samples.
  const LawTable law = table_from(read_fragment_params(law_path("B")));
  SampleOptions opt;  // full FF sample count: the spread is set by the few near-aligned rotations
  auto spread = [&](bool jitter, int variants) {
    TemplateParams tp;
    tp.jitter_enabled = jitter;
    tp.variants = variants;
    const PlateletTemplate t = make_hexagonal_platelet(tp);
    const ConfigSums c = compute_config_sums(t, LawShape{}, 0, opt);
    const Curve cv = class_curve(c, law);
    const CurveFeatures f = curve_features(cv.s, cv.mean);
    EXPECT_TRUE(f.ok);
    double m = 0, m2 = 0;
    for (int j = 0; j < c.nsamples(); ++j) {
      const double v = sample_force(c, j, law, f.s_A);
      m += v;
      m2 += v * v;
    }
    m /= c.nsamples();
    return std::sqrt(m2 / c.nsamples() - m * m) / std::fabs(f.F_A);
  };
  const double jittered = spread(true, TemplateParams{}.variants), aligned = spread(false, 1);
  EXPECT_GT(aligned, 1.2 * jittered) << "jittered " << jittered << ", aligned " << aligned;
  // The acceptance of the default template (16 independently jittered variants): at most 10% of |F_A|.
  EXPECT_LE(jittered, 0.10);
  // One shared jitter pattern lies in register with itself at near-aligned rotations: a larger spread.
  const double shared = spread(true, 1);
  EXPECT_GT(shared, 1.5 * jittered) << "shared " << shared << ", variants " << jittered;
}

TEST(Calibration, FragmentIsReadByTheCaseReader) {
  const auto dir = std::filesystem::temp_directory_path() / "claydem_test_calibration";
  std::filesystem::create_directories(dir);
  const auto file = dir / "case.toml";
  {
    std::ofstream f(file);
    f << "include = [\"" << law_path("B") << "\"]\n"
      << "[scene]\nsource = \"random\"\nplatelets = 2\n[scene.container]\ntype = \"cylinder\"\ndiameter = 3.0\n"
      << "height = 4.0\n[[stages]]\ntype = \"settle\"\nmax_time = 1.0\n";
  }
  const Case c = read_case_file(file.string());
  const auto p = read_fragment_params(law_path("B"));
  for (int k = 0; k < kNumLawClasses; ++k) {
    EXPECT_EQ(c.law[k].A, p[k].A);
    EXPECT_EQ(c.law[k].B, p[k].B);
    EXPECT_EQ(c.law[k].ell, p[k].ell);
  }
  EXPECT_EQ(c.law_shape.k, 1000.0);
  std::filesystem::remove_all(dir);
}

TEST(Calibration, ShearSceneHoldsTheLoadAndReportsFiniteFriction) {
  const LawTable law = table_from(read_fragment_params(law_path("B")));
  ShearOptions o;
  o.load = 1.0;
  o.distance = 0.004;
  o.steps = 4;
  o.angles = {0.3217};
  const ShearResult r = shear_scene(default_template(), law, o);
  ASSERT_EQ(r.paths.size(), 1u);
  const auto& p = r.paths[0];
  ASSERT_EQ(p.x.size(), 5u);
  for (size_t i = 0; i < p.x.size(); ++i) {
    const PairProbe pr = probe_pair(default_template(), law, {0, 0, 0}, {1, 0, 0, 0},
                                    {p.x[i], 0, default_template().thickness + p.s[i]},
                                    quat_from_axis_angle({0, 0, 1}, 0.3217));
    EXPECT_NEAR(pr.force_on_b.z, o.load, 1e-6);           // normal balance
    EXPECT_NEAR(-pr.force_on_b.x, p.Ft[i], 1e-12);         // reported resistance
    EXPECT_GT(p.s[i], 0.0015);                             // slightly pressed, inside r0 = 0.002
    EXPECT_LT(p.s[i], 0.0021);
  }
  EXPECT_TRUE(std::isfinite(r.mu_mean));
  EXPECT_GE(r.mu_peak, r.mu_mean);
  o.load = -1;
  EXPECT_THROW(shear_scene(default_template(), law, o), CalibrationError);
}

TEST(Calibration, CommandLineWritesFragmentTableAndCurves) {
  const auto dir = std::filesystem::temp_directory_path() / "claydem_test_calibrate_cli";
  std::filesystem::remove_all(dir);
  const std::string cmd = std::string(CLAYDEM_BINARY) + " calibrate --targets C --samples 8 8 16 2 2 --no-plot --out " +
                          dir.string() + " > " + (dir.string() + ".log") + " 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  EXPECT_TRUE(std::filesystem::exists(dir / "C.toml"));
  EXPECT_TRUE(std::filesystem::exists(dir / "curves_C.csv"));
  EXPECT_TRUE(std::filesystem::exists(dir / "summary_C.csv"));
  const auto p = read_fragment_params((dir / "C.toml").string());
  EXPECT_GT(p[0].A, 0);
  EXPECT_EQ(p[1].B, 0);  // EF F_R = 0 in case C
  const std::string bad = std::string(CLAYDEM_BINARY) + " calibrate --targets Q --no-plot --out " + dir.string() +
                          " > " + (dir.string() + ".log") + " 2>&1";
  EXPECT_NE(std::system(bad.c_str()), 0);
  std::ifstream log(dir.string() + ".log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  EXPECT_NE(text.find("unknown paper case 'Q'"), std::string::npos) << text;
  std::filesystem::remove_all(dir);
  std::filesystem::remove(dir.string() + ".log");
}

// A law fragment is read back with a case's ranges (host/calibration/output.cpp through CaseReader): a value a
// case would refuse is refused naming the file and the key, and a missing required key is named too.
TEST(Calibration, FragmentReadBackRefusesWhatACaseWouldRefuse) {
  const auto dir = std::filesystem::temp_directory_path() / "claydem_test_fragment_ranges";
  std::filesystem::create_directories(dir);
  const std::string good = R"([law.FF]
A = 2.0
B = 0.5
ell = 0.002
[law.EF]
A = 0.1
ell = 0.002
[law.EE]
A = 0.1
ell = 0.002
[law.FW]
A = 2.0
ell = 0.002
[law.EW]
A = 0.1
ell = 0.002
)";
  auto write = [&](const std::string& name, const std::string& text) {
    std::ofstream(dir / name) << text;
    return (dir / name).string();
  };
  const auto p = read_fragment_params(write("good.toml", good));
  EXPECT_EQ(p[0].A, 2.0);
  EXPECT_EQ(p[0].B, 0.5);
  EXPECT_EQ(p[1].B, 0.0);  // absent B: no long-range repulsion
  auto message = [&](const std::string& name, const std::string& text) {
    return test::thrown_message<CalibrationError>([&] { read_fragment_params(write(name, text)); });
  };
  std::string neg = good;
  neg.replace(neg.find("A = 0.1"), 7, "A = -0.1");
  const std::string m1 = message("negative.toml", neg);
  EXPECT_NE(m1.find("negative.toml"), std::string::npos) << m1;
  EXPECT_NE(m1.find("law.EF.A"), std::string::npos) << m1;
  std::string wide = good;
  wide.replace(wide.find("ell = 0.002"), 11, "ell = 0.5");  // beyond the cutoff 0.010
  const std::string m2 = message("wide.toml", wide);
  EXPECT_NE(m2.find("law.FF.ell"), std::string::npos) << m2;
  std::string missing = good;
  missing.erase(missing.find("[law.EW]"));
  const std::string m3 = message("missing.toml", missing);
  EXPECT_NE(m3.find("law.EW.A"), std::string::npos) << m3;
  std::filesystem::remove_all(dir);
}
