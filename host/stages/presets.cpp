#include "stages/presets.hpp"

#include <cmath>
#include <cstdlib>
#include <map>

#include <fmt/format.h>

#include "case_reader.hpp"
#include "stages/stage_type.hpp"

namespace claydem {

namespace {

using Keys = std::vector<std::pair<std::string, double>>;

// A preset's values were chosen and measured together (docs/speed-accuracy.md), so its stage keys stay here,
// by stage type, rather than with the types.
struct Preset {
  Keys speed;                          // [speed]
  std::map<std::string, Keys> stages;  // by stage type: every stage of it (servo.* go into the stage's servo table)
};

// The values and what they rest on: docs/speed-accuracy.md.
const std::map<std::string, Preset>& presets() {
  static const std::map<std::string, Preset> p = {
      // The paper's protocol as written: real gravity, 1 % velocity reduction every 100 us, the case's step
      // (no settling multiplier), the paper's loading damping 0.02, quasi-static loading (inertial number
      // capped at the fidelity threshold 1e-3), tight equilibrium tolerances.
      {"reference",
       {{{"gravity_factor", 1.0}, {"density_scale", 1.0}},
        {{"settle", {{"dt_scale", 1.0}, {"scale_factor", 0.99}, {"scale_interval", 100.0}, {"local_damping", 0.0},
         {"viscous_damping", 0.0}, {"ke_per_platelet", 1e-9}, {"max_speed", 1e-4}, {"unbalanced", 0.01}, {"window", 3}}},
         {"compress", {{"dt_scale", 1.0}, {"local_damping", 0.02}, {"tolerance", 0.02}, {"unbalanced", 0.01},
                       {"consecutive", 5}, {"servo.speed_fraction", 0.1}, {"servo.inertial_cap", 1e-3}}}}}},
      // NOT validated against the reference, which did not finish at CI size (docs/speed-accuracy.md). Settling:
      // the quick preset's dynamics (the only ones measured to finish on the CPU at CI size; with weaker drag,
      // dt_scale 8 diverged and the previous candidate's gravity x100, dt_scale 4, x0.99 every 1 us did not
      // settle) with the reference's tolerances (measured: case B seed 11 settles after 78 us instead of 60,
      // e 10.604 against 10.607). Loading: the previous candidate's values; measured to give the quick loading's e
      // within one sample's spread (session 15), and an e at 12.8 kPa within the reference loading's spread over its
      // perturbed runs for CI B and CI A (six runs each; production's mean of nine runs 4.9 % below B's and 0.5 %
      // below A's, the standard errors ~10 % of e, so within the spread, not resolved to 2 %; sessions 16-27;
      // docs/speed-accuracy.md, "The reference loading").
      {"production",
       {{{"gravity_factor", 4000.0}, {"density_scale", 1.0}},
        {{"settle", {{"dt_scale", 8.0}, {"scale_factor", 0.95}, {"scale_interval", 0.04}, {"local_damping", 0.0},
                     {"viscous_damping", 0.0}, {"ke_per_platelet", 1e-9}, {"max_speed", 1e-4}, {"unbalanced", 0.01},
                     {"window", 3}}},
         {"compress", {{"dt_scale", 3.0}, {"local_damping", 0.05}, {"tolerance", 0.03}, {"unbalanced", 0.02},
                       {"consecutive", 4}, {"servo.speed_fraction", 0.1}, {"servo.inertial_cap", 0.02}}}}}},
      // The options the CI cases ran with before presets existed (cases/ci/common.toml, measured there), but
      // for the servo's inertial cap: 0.2 until session 6, when CI cases E and F showed that it lets a platen
      // that the platelets adhere to swing and pull the sample apart (E missed 5 kPa, F's e rose 3.2 -> 7.5
      // unloading to 1 kPa); with 0.02 E met every target (docs/speed-accuracy.md, "The servo's inertial cap").
      {"quick",
       {{{"gravity_factor", 4000.0}, {"density_scale", 1.0}},
        {{"settle", {{"dt_scale", 8.0}, {"scale_factor", 0.95}, {"scale_interval", 0.04}, {"local_damping", 0.0},
                     {"viscous_damping", 0.0}, {"ke_per_platelet", 2e-7}, {"max_speed", 3e-3}, {"unbalanced", 0.05},
                     {"window", 3}}},
         {"compress", {{"dt_scale", 3.0}, {"local_damping", 0.1}, {"tolerance", 0.05}, {"unbalanced", 0.05},
                       {"consecutive", 3}, {"servo.speed_fraction", 0.1}, {"servo.inertial_cap", 0.02}}}}}},
  };
  return p;
}

bool integer_key(const std::string& k) { return k == "window" || k == "consecutive"; }

void fill(toml::table& t, const Keys& keys) {
  for (const auto& [path, v] : keys) {
    toml::table* into = &t;
    std::string key = path;
    if (const auto dot = path.find('.'); dot != std::string::npos) {
      const std::string sub = path.substr(0, dot);
      key = path.substr(dot + 1);
      if (!t.contains(sub)) t.insert(sub, toml::table{});
      into = t[sub].as_table();
      if (!into) continue;  // not a table: the stage reader reports it
    }
    if (into->contains(key)) continue;  // the case's own key wins
    if (integer_key(key))
      into->insert(key, static_cast<int64_t>(std::llround(v)));
    else
      into->insert(key, v);
  }
}

}  // namespace

const std::vector<std::string>& speed_preset_names() {
  static const std::vector<std::string> n = {"reference", "production", "quick"};
  return n;
}

void apply_speed_preset(toml::table& root, const std::string& file) {
  const toml::table* speed = root["speed"].as_table();
  if (!speed || !speed->contains("preset")) return;
  CaseReader r(root, file);
  const std::string name = r.string("speed.preset", std::nullopt, speed_preset_names());
  const Preset& p = presets().at(name);
  fill(*root["speed"].as_table(), p.speed);
  if (toml::array* stages = root["stages"].as_array())
    for (auto& n : *stages) {
      toml::table* st = n.as_table();
      if (!st) continue;
      // A type the preset has no values for (or a bad type, which the stage reader reports) gets none.
      const auto type = (*st)["type"].value<std::string>();
      if (!type) continue;
      if (const auto keys = p.stages.find(*type); keys != p.stages.end()) fill(*st, keys->second);
    }
}

namespace {
// Session 9's loading study (bench/loading_study.py --label loading-filter-ci-cpu, the stress-filtered servo):
// e at 12.8 kPa against the one-sample spread, five runs of each base with only the step changed by up to 2e-6.
#define CLAYDEM_LOADING_SPREAD \
  "the base and four runs with only the step changed by up to 2e-6: B 2.329-3.495, A 2.327-3.419; with the final servo B " \
  "1.713-3.549, A 2.201-3.361"
// Session 14's settling runs at reduced size (453 platelets) and full size (3628), the quick preset's settling but
// for gravity and drag (docs/speed-accuracy.md, "Weight and impact speed"); seeds 11 and 12 of the quick preset's
// reduced B (8.50, 8.41) give its spread.
#define CLAYDEM_WEIGHT_IMPACT \
  "settled e of reduced case B with gravity x4000 and drag 1.28 /us (the quick preset): 8.50, 8.41 (seeds 11, 12); " \
  "x400, drag 1.28: 11.09, 10.60, 10.94 (seeds 11-13); x400, drag 0.128 (x4000's terminal speed): 8.25; x4000, drag " \
  "12.8 (x400's terminal speed): 8.80; reduced A x4000: 8.37, 7.67, x400 with drag 1.28: 7.97, 7.64; full-size B " \
  "x4000: 6.435, x400 " \
  "with drag 0.128: 8.268; CI size (31), seeds 11-13, x4000 -> x400 -> x40 with drag 1.28: B 10.03-13.00 -> " \
  "11.70-13.07 -> 12.40-12.83, A 8.99-9.15 -> 9.49-9.98 -> 10.08-11.25 (the paper: B 15, A 3); loaded e at 12.8 " \
  "kPa within one sample's spread: reduced B x4000 1.62, 1.41, x400 1.43, 1.58; full-size B 1.293, 1.306"
// bench/bench_energy_drift (session 15): undamped periodic stacks of 30 platelets at 0.03 um/us with the laws and
// steps of CI cases A, B and D, 1 us simulated at each multiple of the case's step.
#define CLAYDEM_STEP_ENERGY                                                                                        \
  "undamped stacks of 30 platelets at 0.03 um/us with the CI cases' laws and steps (A, B, D): energy fluctuation " \
  "6.4e-4-8.1e-4 of the peak kinetic energy at x1 the step, 2.7e-3-3.1e-3 at x2, 5.8e-3-7.2e-3 at x3, "          \
  "1.2e-2-1.4e-2 at x4 (second order); x8 (the quick preset's settle dt_scale) blew up within 50 steps"
// bench/template_study.py (session 15): CI case B, seeds 11-13, the whole programme, default template against two
// coarser ones recalibrated to the same platelet-level targets (cases/template).
#define CLAYDEM_TEMPLATE_RESOLUTION                                                                                  \
  "CI cases B and A, seeds 11-13, templates of 367 and 241 spheres recalibrated to the same platelet-level targets: " \
  "3-5 x faster; settled e B 10.37 and 10.46 (default 10.03-13.00); e at 12.8 kPa B 3.87-4.55 and 3.85-4.20 against " \
  "2.51-3.38, A 2.70-3.75 and 4.22-4.72 against 2.06-2.48 with the default 781-sphere template; 2 of 6 coarse A "     \
  "runs diverged (overlapping platelets in loading, the x8 settle step)"
const char* const kLooseEquilibriumMeasured =
    "CI case B from one settled sample, the quick preset's tolerance 0.05, unbalanced 0.05, 3 checks instead of the "
    "reference's 0.02, 0.01, 5: e 3.415 instead of 2.249 at 12.8 kPa (" CLAYDEM_LOADING_SPREAD ")";
}  // namespace

const std::vector<ValidatedRange>& validated_ranges() {
  // Validated = measured to change what users read by less than the tolerance of the study against the
  // reference protocol. No option has been measured against the reference yet (docs/speed-accuracy.md), so
  // each range is the reference protocol's own value (or, for options that cannot change the physics,
  // every allowed value, with the test that shows it).
  static const std::vector<ValidatedRange> v = {
      {"speed.gravity_factor", 1.0, 1.0, "reference protocol (real gravity); the reference itself did not finish",
       CLAYDEM_WEIGHT_IMPACT, "Weight and impact speed"},
      {"speed.density_scale", 1.0, 1.0, "reference protocol; no other value measured against it"},
      {"time.factor", 0.0, 0.2, "the automatic step's default safety factor; larger not measured against the reference",
       CLAYDEM_STEP_ENERGY, "The step's energy error"},
      {"settle.dt_scale", 0.0, 1.0, "reference protocol (settling step no larger than stability needs)",
       CLAYDEM_STEP_ENERGY "; the dilute settle runs at x8 (the CI and reduced cases settled with it)",
       "The step's energy error"},
      {"settle.drag", 0.0, 1.0050335853501e-4, "reference protocol: velocities x0.99 every 100 us = 1.005e-4 /us",
       CLAYDEM_WEIGHT_IMPACT, "Weight and impact speed"},
      {"settle.local_damping", 0.0, 0.0, "the paper names only its velocity scaling while settling"},
      {"settle.ke_per_platelet", 0.0, 1e-9, "reference tolerance (fJ)"},
      {"settle.max_speed", 0.0, 1e-4, "reference tolerance (um/us)"},
      {"settle.unbalanced", 0.0, 0.01, "reference tolerance"},
      // The loading options' "measured" lines: CI size, one settled sample per case, each option alone from the
      // quick preset's loading (bench/loading_study.py, session 9, docs/speed-accuracy.md "The servo's stress
      // filter"); the loaded e of one sample moved by up to 30 % under a change of the step by 1e-6 or 2e-6 alone,
      // so an effect is read against that.
      {"compress.dt_scale", 0.0, 1.0, "reference protocol",
       "CI cases from one settled sample, dt_scale 3 instead of 1: e 3.415 instead of 2.626 at 12.8 kPa (B), 2.710 "
       "instead of 2.439 (A); " CLAYDEM_LOADING_SPREAD "; energy (bench/bench_energy_drift, \"The step's energy "
       "error\"): " CLAYDEM_STEP_ENERGY},
      {"compress.local_damping", 0.02, 0.02, "the paper loads with local damping 0.02",
       "CI cases from one settled sample, 0.1 instead of 0.02: e 3.415 instead of 2.538 at 12.8 kPa (B), 2.710 "
       "instead of 2.664 (A); " CLAYDEM_LOADING_SPREAD},
      {"compress.tolerance", 0.0, 0.02, "reference tolerance", kLooseEquilibriumMeasured},
      {"compress.unbalanced", 0.0, 0.01, "reference tolerance", kLooseEquilibriumMeasured},
      {"compress.consecutive", 5, 1e9, "reference tolerance (checks in a row)", kLooseEquilibriumMeasured},
      {"compress.servo.speed_fraction", 0.0, 0.1, "the servo's default speed limit",
       "CI cases B and A from one settled sample each, production's loading (inertial cap 0.02) with 0.3: the same e "
       "at every target in all ten runs (five step perturbations a case; B's series.csv byte for byte), because the "
       "cap binds before the speed limit; not measured with a looser cap",
       "The servo's speed limit (session 25)"},
      {"compress.servo.inertial_cap", 0.0, 1e-3, "quasi-static loading (inertial number <= 1e-3)",
       "CI case B from one settled sample, e at 12.8 kPa with cap 0.2: 1.621, 0.02: 3.415, 0.005: 3.477 ("
       CLAYDEM_LOADING_SPREAD "); with the reference's 1e-3 the platen had not met 0.8 kPa after 2479 us (11 M "
       "steps; the whole programme at 0.02: 1.19 M); the whole reference loading (this cap, dt_scale 1, damping 0.02, "
       "the reference's tolerances) of the same samples held e 5.45-6.32 (B, six runs) at 0.2 kPa, above five quick "
       "(4.24-5.36) and five production loadings (4.22-5.28), and 4.93-6.06 (A, six; its quick and production "
       "loadings 4.91-5.38, 4.16-5.38), after 34-44 M (B) and 20-33 M (A) steps, and ended at 12.8 kPa at 2.16-3.45 "
       "(B, six, mean 2.61; production's nine 2.49) and 1.98-2.97 (A, six, mean 2.52; production's nine 2.51)"},
      {"platelet.face_spacing", 0.032, 0.032, "the default template, for which the paper's laws were calibrated",
       CLAYDEM_TEMPLATE_RESOLUTION, "The template's resolution"},
      {"platelet.edge_spacing", 0.02, 0.02, "the default template, for which the paper's laws were calibrated",
       CLAYDEM_TEMPLATE_RESOLUTION, "The template's resolution"},
      // Skin only decides how often lists are rebuilt; the rebuild bound keeps every pair inside the cutoff
      // in the list (tests/test_neighbours.cpp compares with brute force), so any allowed skin is exact.
      {"neighbours.skin", 0.0, 0.5, "exact for any skin: the list rebuild bound (tests/test_neighbours.cpp)"},
  };
  return v;
}
#undef CLAYDEM_LOADING_SPREAD
#undef CLAYDEM_WEIGHT_IMPACT
#undef CLAYDEM_STEP_ENERGY
#undef CLAYDEM_TEMPLATE_RESOLUTION

std::vector<std::string> unvalidated_options(const Case& c) {
  std::vector<std::string> out;
  auto check = [&](const std::string& option, const std::string& where, double value) {
    for (const auto& r : validated_ranges())
      if (r.option == option && !(value >= r.lo * (1 - 1e-9) && value <= r.hi * (1 + 1e-9)))
        out.push_back(r.measured.empty()
                          ? fmt::format("{}{} = {:.6g} is outside the validated range [{:.6g}, {:.6g}] ({}): its effect on "
                                        "the answer has not been measured (docs/speed-accuracy.md)",
                                        option, where, value, r.lo, r.hi, r.basis)
                          : fmt::format("{}{} = {:.6g} is outside the validated range [{:.6g}, {:.6g}] ({}); measured: {} "
                                        "(docs/speed-accuracy.md, \"{}\")",
                                        option, where, value, r.lo, r.hi, r.basis, r.measured, r.section));
  };
  check("speed.gravity_factor", "", c.speed.gravity_factor);
  check("speed.density_scale", "", c.speed.density_scale);
  if (!c.time.dt) check("time.factor", "", c.time.factor);
  check("neighbours.skin", "", c.neighbours.skin);
  if (c.template_file.empty()) {  // the generator's template (a template file is the user's own)
    check("platelet.face_spacing", "", c.platelet.face_spacing);
    check("platelet.edge_spacing", "", c.platelet.edge_spacing);
  }
  for (const auto& st : c.stages) {
    const std::string where = " (stage " + st.name + ")";
    const std::string k = st.type + ".";
    check(k + "dt_scale", where, st.dt_scale);
    check(k + "local_damping", where, st.local_damping);
    check(k + "unbalanced", where, st.unbalanced);
    for (const auto& [key, value] : stage_type(st.type).speed_options(st)) check(k + key, where, value);
  }
  const std::string precision = c.backend.mode("cuda", "precision", "double");
  if (precision != "double" && c.backend.name != "cpu")
    out.push_back(fmt::format("backend.cuda.precision = {} (CUDA backend): only double precision is validated; mixed "
                              "was measured on one reduced B settle only (settled e 8.883 against double's "
                              "8.509-9.472 over three perturbed steps, at 0.4 x double's speed: it runs the sphere "
                              "path), and its loading not at all (docs/speed-accuracy.md, \"Precision\")",
                              precision));
  return out;
}

}  // namespace claydem
