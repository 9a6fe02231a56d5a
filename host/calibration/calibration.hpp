// Calibration of the sphere-level law (A, B, ell per class) from platelet-level targets (r0, F_A, F_R),
// by the paper's procedure (design section 3, paper section 2.2.2): two platelets (or a platelet and a wall)
// in the idealised configuration of each class, many random relative rotations about the contact normal with
// small random offsets, the mean normal force against separation, fitted to the targets.
//
// The law is linear in (a_alpha = A ell^alpha, a_beta = A ell^beta, B) at fixed separations, so the
// platelet-level force in one sample at separation s is, summed over the classes k of the interacting pairs,
//     F(s) = sum_k  a_alpha,k S_alpha,k(s) - a_beta,k S_beta,k(s) + B_k S_L,k(s)
// with S_alpha = sum c r^-alpha, S_beta = sum c r^-beta, S_L = sum c (1 - L(r)) over the pairs of class k
// (c: the pair's direction cosine with the contact normal). These sums depend on geometry only, not on any
// fitted parameter, so they are computed once per configuration on a separation grid; every fit afterwards
// is arithmetic on them. See docs/CALIBRATION.md.
#pragma once
#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/vec.hpp"

namespace claydem::calib {

class CalibrationError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// ---- targets ---------------------------------------------------------------------------------------------

// Platelet-level targets of one class (nN, um). F_A < 0 (attractive minimum), F_R >= 0 (long-range
// repulsive maximum; 0: none, then B = 0), r0 > 0 (equilibrium: the closest zero crossing).
struct ClassTargets {
  double r0 = 0.002;
  double F_A = -10;
  double F_R = 0;
};

struct CaseTargets {
  std::string name;         // "A".."F" or a user name
  std::string description;  // e.g. "acidic"
  std::array<ClassTargets, kNumLawClasses> cls{};
};

// Paper Table 1 (r0 = 0.002 um everywhere); FW uses the FF targets and EW the EF targets (paper 2.2.2).
CaseTargets paper_targets(const std::string& id);  // "A".."F"; throws CalibrationError otherwise
std::vector<std::string> paper_case_ids();         // {"A", ..., "F"}

// Checks the targets against the law shape; throws CalibrationError naming the case, the class and the
// rule (F_A >= 0, F_R < 0, r0 <= 0 or r0 >= cutoff, non-finite values).
void validate_targets(const CaseTargets& t, const LawShape& shape);

// Reads a targets file (TOML): name = "...", [FF] r0 = , F_A = , F_R = ; ... every class required except
// FW (defaults to FF) and EW (defaults to EF). Strict: unknown keys are errors.
CaseTargets read_targets_file(const std::string& path);

// ---- sampling ---------------------------------------------------------------------------------------------

struct SampleOptions {
  // Samples (random relative rotations + offsets) per configuration FF, EF, EE, FW, EW.
  std::array<int, kNumLawClasses> samples{256, 64, 256, 32, 32};
  double offset = 0.02;        // um, radius of the disc of random in-plane COM offsets (FF, EF)
  double ee_offset_z = 0.002;  // um, EE: max out-of-plane offset (the along-edge offset spans one zig-zag period)
  double s_lo = 0.0005;        // um, separation grid
  double s_hi = 0.0110;
  double ds = 2.5e-5;
  std::uint64_t seed = 20221212;
};

// One interacting (or possibly interacting) sphere pair of a sample: centre offset from the fixed sphere to
// the moving sphere at s = 0; at separation s it is d0 + s n. For a wall pair d0.z is the centre's height
// above the wall at s = 0 and rsum the sphere radius.
struct PairGeom {
  Vec3 d0;
  double rsum;
  int cls;
};

struct Sample {
  double angle = 0;  // rad, rotation about the contact normal
  Vec3 offset{0, 0, 0};
  int edge_a = -1, edge_b = -1, flip = 0;
  int variant_a = 0, variant_b = 0;  // template variants of the two bodies
  // Poses at s = 0 (fixed body a, moving body b; walls: only b). b moves along n with s.
  Vec3 xa{0, 0, 0}, xb{0, 0, 0};
  Quat qa{1, 0, 0, 0}, qb{1, 0, 0, 0};
  std::vector<PairGeom> pairs;
};

// Number of per-pair sums: 0 = sum c r^-alpha, 1 = sum c r^-beta, 2 = sum c (1 - L(r)).
constexpr int kTerms = 3;

struct ConfigSums {
  int config = 0;       // LawClass index: the configuration of that class
  bool wall = false;
  Vec3 normal{0, 0, 1};
  std::vector<double> s;  // grid
  std::vector<Sample> samples;
  // per[((j * ns + i) * kNumLawClasses + k) * kTerms + t], mean[(i * kNumLawClasses + k) * kTerms + t]
  std::vector<double> per, mean;
  std::array<long long, kNumLawClasses> pairs_at_lo{};  // pairs in range at s_lo (all samples), by class
  int ns() const { return static_cast<int>(s.size()); }
  int nsamples() const { return static_cast<int>(samples.size()); }
};

// Builds the samples of one configuration and its sums. `moving`: template of the moving body b (default:
// the same as the fixed body a, as in a run where every platelet shares one template); a second, differently
// jittered template shows what per-platelet jitter would give.
ConfigSums compute_config_sums(const PlateletTemplate& t, const LawShape& shape, int config,
                               const SampleOptions& opt, const PlateletTemplate* moving = nullptr);

// All five configurations.
struct Sums {
  std::array<ConfigSums, kNumLawClasses> cfg;
  SampleOptions options;
  LawShape shape;
};
Sums compute_sums(const PlateletTemplate& t, const LawShape& shape, const SampleOptions& opt,
                  const PlateletTemplate* moving = nullptr);

// Exact platelet-level normal force on the moving body of one sample at separation s (direct pair sum).
double sample_force(const ConfigSums& c, int sample, const LawTable& law, double s);
// Mean over samples, direct.
double mean_force(const ConfigSums& c, const LawTable& law, double s);

// ---- fitting -----------------------------------------------------------------------------------------------

struct CurveFeatures {
  bool ok = false;
  std::string why;  // when !ok
  double r0 = 0;    // closest zero crossing (repulsive -> attractive)
  double s_A = 0, F_A = 0;  // attractive minimum beyond r0
  double s_R = 0, F_R = 0;  // largest force beyond s_A (0 where the curve only returns to zero)
};

// Features of a curve given on a grid (linear root, parabolic extrema).
CurveFeatures curve_features(const std::vector<double>& s, const std::vector<double>& F);

struct ClassResult {
  LawClassParams params;
  ClassTargets target;
  CurveFeatures achieved;  // exact, from the direct mean over samples
  double spread_at_min = 0;    // std over samples of the force at achieved.s_A, nN
  double spread_range = 0;     // max - min over samples at s_A, nN
  double spread_r0 = 0;        // std over samples of the force at r0, nN
};

struct CaseResult {
  CaseTargets targets;
  LawShape shape;
  std::array<ClassResult, kNumLawClasses> cls;
  int sweeps = 0;
  LawTable law() const;
};

// Fits every class. `sums` must come from the same template and law shape. Throws CalibrationError when a
// target cannot be met, naming the class and the reachable range.
CaseResult fit_case(const Sums& sums, const CaseTargets& targets);

// Per-class curves of a fitted case on the grid: mean, std, min, max over samples.
struct Curve {
  std::vector<double> s, mean, std, min, max;
};
Curve class_curve(const ConfigSums& c, const LawTable& law);

// ---- output ------------------------------------------------------------------------------------------------

// The law fragment (a [law] section and [law.FF] .. [law.EW]) that case files include.
std::string fragment_toml(const CaseResult& r, const PlateletTemplate& t, const SampleOptions& opt,
                          const std::string& provenance);
// Reads A, B, ell of every class from a fragment (toml), for tests and checks.
std::array<LawClassParams, kNumLawClasses> read_fragment_params(const std::string& path);
std::string result_table(const CaseResult& r);
void write_curves_csv(const std::string& path, const Sums& sums, const CaseResult& r);
void write_summary_csv(const std::string& path, const CaseResult& r);

// ---- shear scene -------------------------------------------------------------------------------------------

struct ShearOptions {
  double load = 1.0;        // nN, normal load pressing the two platelets together
  double distance = 0.10;   // um, sliding distance
  int steps = 50;
  std::vector<double> angles{0.3217, 0.9, 1.7};  // rad, relative rotations about the normal (incommensurate)
};

struct ShearResult {
  double load = 0;
  struct Path {
    double angle = 0;
    std::vector<double> x, s, Ft;  // tangential position, separation, tangential resistance (nN)
    double mean_Ft = 0, max_Ft = 0;
  };
  std::vector<Path> paths;
  double mu_mean = 0;  // mean over paths and positions of Ft / load
  double mu_peak = 0;  // mean over paths of the peak Ft / load
};

// Two FF platelets under a normal load, one slid quasi-statically past the other: at each tangential step
// the normal separation is relaxed until the normal force balances the load (orientation held fixed); the
// tangential resistance is minus the force from the fixed platelet on the slid one along the sliding
// direction. Uses probe_pair (the brute-force oracle).
ShearResult shear_scene(const PlateletTemplate& t, const LawTable& law, const ShearOptions& opt);

}  // namespace claydem::calib
