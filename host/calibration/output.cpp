// Calibration outputs: the law fragment, the target-vs-achieved table, curve and summary CSVs.
#include <cmath>
#include <fmt/format.h>
#include <fstream>
#include <sstream>

#include <toml++/toml.h>

#include "calibration/calibration.hpp"
#include "case.hpp"
#include "case_reader.hpp"

namespace claydem::calib {

namespace {
double pct(double v, double ref) { return 100.0 * v / std::fabs(ref); }
}  // namespace

std::string fragment_toml(const CaseResult& r, const PlateletTemplate& t, const SampleOptions& opt,
                          const std::string& provenance) {
  std::ostringstream o;
  const CaseTargets& tg = r.targets;
  o << fmt::format("# claydem law fragment: paper case {} ({}), calibrated sphere-level law parameters.\n", tg.name,
                   tg.description);
  o << "# Units: um, nN (design section 1). Include it from a case file: include = [\"laws/" << tg.name << ".toml\"].\n";
  o << "# Written by `" << provenance << "` (docs/CALIBRATION.md); do not edit by hand, re-run instead.\n";
  o << fmt::format("# Valid for the template it was fitted with: {} spheres ({} face, {} edge), thickness {} um;\n",
                   t.count(), t.count_kind(kFace), t.count_kind(kEdge), t.thickness);
  o << "# a case that changes [platelet] must be recalibrated.\n";
  o << fmt::format("# Samples FF/EF/EE/FW/EW: {}/{}/{}/{}/{}, offsets {} um, seed {}.\n", opt.samples[0], opt.samples[1],
                   opt.samples[2], opt.samples[3], opt.samples[4], opt.offset, opt.seed);
  o << "# Platelet-level targets and what the fitted law gives (mean over samples):\n";
  o << "#   class  r0 target/achieved (um)   F_A target/achieved (nN)   F_R target/achieved (nN)   std at min (% |F_A|)\n";
  for (int k = 0; k < kNumLawClasses; ++k) {
    const ClassResult& c = r.cls[k];
    o << fmt::format("#   {:<5}  {:.4g} / {:.6f}          {:<8g} / {:<11.6g}     {:<6g} / {:<11.5g}     {:.2f}\n",
                     kLawClassNames[k], c.target.r0, c.achieved.r0, c.target.F_A, c.achieved.F_A, c.target.F_R,
                     c.achieved.F_R, pct(c.spread_at_min, c.target.F_A));
  }
  o << "\n[law]\n";
  o << fmt::format("alpha = {}\nbeta = {}\nk = {}          # 1/um\nr_logistic = {}   # um\ncutoff = {}       # um\n",
                   r.shape.alpha, r.shape.beta, fmt::format("{:.1f}", r.shape.k), r.shape.r_logistic, r.shape.cutoff);
  for (int k = 0; k < kNumLawClasses; ++k) {
    const LawClassParams& p = r.cls[k].params;
    o << fmt::format("\n[law.{}]\nA = {:.12g}    # nN\nB = {:.12g}    # nN\nell = {:.12g}  # um\n", kLawClassNames[k], p.A,
                     p.B, p.ell);
  }
  return o.str();
}

std::array<LawClassParams, kNumLawClasses> read_fragment_params(const std::string& path) {
  toml::table root;
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw CalibrationError(path + ": " + std::string(e.description()));
  }
  // Through the case reader, with the ranges a case gets (host/case.cpp), so a fragment that a case would
  // refuse is refused here too, naming the file and the key.
  const CaseReader r(root, path);
  std::array<LawClassParams, kNumLawClasses> p{};
  try {
    p = read_law_classes(r, read_law_shape(r).cutoff);
  } catch (const CaseError& e) {
    throw CalibrationError(e.what());
  }
  return p;
}

std::string result_table(const CaseResult& r) {
  std::ostringstream o;
  o << fmt::format("case {} ({}): fitted in {} sweep(s)\n", r.targets.name, r.targets.description, r.sweeps);
  o << fmt::format("{:<5} {:>11} {:>11} {:>14} {:>14} {:>9} {:>11} {:>9} {:>7} {:>9} {:>12}\n", "class", "A nN",
                   "B nN", "ell um", "r0 um", "r0 err%", "F_A nN", "F_A err%", "F_R nN", "F_R err%",
                   "std@min %FA");
  for (int k = 0; k < kNumLawClasses; ++k) {
    const ClassResult& c = r.cls[k];
    const double er0 = 100.0 * (c.achieved.r0 / c.target.r0 - 1);
    const double efa = pct(c.achieved.F_A - c.target.F_A, c.target.F_A);
    const double efr = pct(c.achieved.F_R - c.target.F_R, c.target.F_A);
    o << fmt::format("{:<5} {:>11.5g} {:>11.5g} {:>14.8f} {:>14.8f} {:>9.4f} {:>11.5g} {:>9.4f} {:>7.4g} {:>9.4f} {:>12.2f}\n",
                     kLawClassNames[k], c.params.A, c.params.B, c.params.ell, c.achieved.r0, er0, c.achieved.F_A, efa,
                     c.achieved.F_R, efr, pct(c.spread_at_min, c.target.F_A));
  }
  o << "(errors: r0 relative to r0; F_A and F_R relative to |F_A|; std@min: std over samples of the force at the\n"
       " mean curve's minimum, % of |F_A|)\n";
  return o.str();
}

void write_curves_csv(const std::string& path, const Sums& sums, const CaseResult& r) {
  std::ofstream f(path);
  if (!f) throw CalibrationError(path + ": cannot write");
  f << "class,s_um,mean_nN,std_nN,min_nN,max_nN\n";
  const LawTable law = r.law();
  for (int k = 0; k < kNumLawClasses; ++k) {
    const Curve c = class_curve(sums.cfg[k], law);
    for (size_t i = 0; i < c.s.size(); ++i)
      f << fmt::format("{},{:.7g},{:.9g},{:.6g},{:.9g},{:.9g}\n", kLawClassNames[k], c.s[i], c.mean[i], c.std[i],
                       c.min[i], c.max[i]);
  }
}

void write_summary_csv(const std::string& path, const CaseResult& r) {
  std::ofstream f(path);
  if (!f) throw CalibrationError(path + ": cannot write");
  f << "case,class,A_nN,B_nN,ell_um,r0_target_um,F_A_target_nN,F_R_target_nN,r0_um,s_A_um,F_A_nN,s_R_um,F_R_nN,"
       "std_at_min_nN,range_at_min_nN,std_at_r0_nN\n";
  for (int k = 0; k < kNumLawClasses; ++k) {
    const ClassResult& c = r.cls[k];
    f << fmt::format("{},{},{:.12g},{:.12g},{:.12g},{},{},{},{:.9g},{:.9g},{:.9g},{:.9g},{:.9g},{:.6g},{:.6g},{:.6g}\n",
                     r.targets.name, kLawClassNames[k], c.params.A, c.params.B, c.params.ell, c.target.r0, c.target.F_A,
                     c.target.F_R, c.achieved.r0, c.achieved.s_A, c.achieved.F_A, c.achieved.s_R, c.achieved.F_R,
                     c.spread_at_min, c.spread_range, c.spread_r0);
  }
}

}  // namespace claydem::calib
