#include "stages/stage_config.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <stdexcept>

namespace claydem {

std::vector<double> geometric_programme(double start, double end, double ratio) {
  if (!(start > 0) || !(end > 0) || !(ratio > 0) || ratio == 1.0)
    throw std::invalid_argument("programme: start, end and ratio must be positive and ratio != 1");
  if ((ratio > 1) != (end >= start) && end != start)
    throw std::invalid_argument("programme: ratio > 1 needs end >= start (loading), ratio < 1 needs end <= start");
  std::vector<double> p;
  const double tol = 1e-9 * std::max(start, end);
  for (double s = start; ratio > 1 ? s <= end + tol : s >= end - tol; s *= ratio) {
    p.push_back(s);
    if (p.size() > 10000) throw std::invalid_argument("programme: more than 10000 targets");
  }
  // End exactly on `end` when the series misses it (e.g. 12.8 -> 1 by halving ends at 1.6; add 1).
  if (std::fabs(p.back() - end) > tol) p.push_back(end);
  return p;
}

StageConfig read_stage(const toml::table& t, const std::string& file, size_t i, toml::table* resolved) {
  std::string where = file + " [[stages]] #" + std::to_string(i + 1);
  CaseReader sr(t, where);
  StageConfig st;
  st.type = sr.string("type", std::nullopt, {"settle", "compress"});
  st.name = sr.string("name", st.type + "_" + std::to_string(i + 1));
  // A stage name goes into CSV fields, JSON strings, snapshot file names and ParaView grid names unquoted.
  const bool safe_name = !st.name.empty() && st.name.size() <= 64 && st.name[0] != '.' && st.name[0] != '-' &&
                         std::all_of(st.name.begin(), st.name.end(), [](char ch) {
                           return std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-' || ch == '.';
                         });
  if (!safe_name)
    sr.fail("name", "= \"" + st.name + "\": a stage name may use only letters, digits, '_', '-' and '.' (not first), "
                    "at most 64 characters: it names files and goes into CSV and JSON fields");
  where += " (\"" + st.name + "\")";
  CaseReader r(t, where);
  r.accept("type");
  r.accept("name");
  st.dt_scale = r.number("dt_scale", 1.0, 0.01, 100.0, "(multiplies the case's time step; a speed option)", true);
  st.check_interval = r.number("check_interval", 1.0, 0.0, 1e9, "us", true);
  st.local_damping = r.number("local_damping", st.type == "compress" ? 0.02 : 0.0, 0.0, 1.0,
                              "(Cundall coefficient; the paper loads with 0.02)", false, true);
  st.viscous_damping = r.number("viscous_damping", 0.0, 0.0, 1e6, "1/us");
  st.gravity = r.boolean("gravity", true);
  if (st.type == "settle") {
    st.max_time = r.number("max_time", std::nullopt, 0.0, 1e12, "us", true);
    st.scale_factor = r.number("scale_factor", 0.99, 0.0, 1.0, "(velocity multiplier)", true);
    st.scale_interval = r.number("scale_interval", 100.0, 0.0, 1e12, "us", true);
    st.ke_per_platelet = r.number("ke_per_platelet", 1e-9, 0.0, 1e12, "fJ");
    st.max_speed = r.number("max_speed", 1e-4, 0.0, 1e6, "um/us");
    st.window = static_cast<int>(r.integer("window", 3, 1, 1000000));
    // Mechanical equilibrium, not only slowness (issue 11): at rest before the fall, a sample is slow too.
    st.unbalanced = r.number("unbalanced", 0.01, 0.0, 10.0, "(unbalanced-force ratio)", true);
    st.supported = r.boolean("supported", true);
    if (r.has("min_time"))
      st.min_time = r.number("min_time", std::nullopt, 0.0, 1e12, "us (absent: the fall time over the mean spacing)");
  } else {
    // Per target: the hard limit on simulated time.
    st.max_time = r.number("max_time", std::nullopt, 0.0, 1e12, "us (per target of the programme)", true);
    const bool has_list = r.has("targets");
    const bool has_series = r.has("sigma_start") || r.has("sigma_end") || r.has("ratio");
    if (has_list && has_series)
      r.fail("targets", "give either targets = [...] or sigma_start/sigma_end/ratio, not both");
    if (!has_list && !has_series)
      r.fail("targets", "missing: a compress stage needs targets = [kPa, ...] or sigma_start, sigma_end (and ratio)");
    if (has_list) {
      st.programme = r.numbers("targets", 1, 10000, 1e-9, 1e9, "kPa");
      for (size_t k = 1; k < st.programme.size(); ++k)
        if (st.programme[k] == st.programme[k - 1])
          r.fail("targets[" + std::to_string(k) + "]", "repeats the previous target " + fmt_num(st.programme[k]) + " kPa");
    } else {
      const double s0 = r.number("sigma_start", std::nullopt, 0.0, 1e9, "kPa", true);
      const double s1 = r.number("sigma_end", std::nullopt, 0.0, 1e9, "kPa", true);
      const double q = r.number("ratio", s1 >= s0 ? 2.0 : 0.5, 0.0, 1e3, "(target multiplier per step, != 1)", true);
      if (q == 1.0) r.fail("ratio", "= 1 never reaches sigma_end; use e.g. 2 (loading) or 0.5 (unloading)");
      if (s1 > s0 && q < 1) r.fail("ratio", "= " + fmt_num(q) + " < 1 but sigma_end > sigma_start: loading needs ratio > 1");
      if (s1 < s0 && q > 1) r.fail("ratio", "= " + fmt_num(q) + " > 1 but sigma_end < sigma_start: unloading needs ratio < 1");
      st.programme = s0 == s1 ? std::vector<double>{s0} : geometric_programme(s0, s1, q);
    }
    st.tolerance = r.number("tolerance", 0.02, 0.0, 1.0, "(relative stress tolerance)", true, true);
    st.unbalanced = r.number("unbalanced", 0.01, 0.0, 10.0, "(unbalanced-force ratio)", true);
    st.consecutive = static_cast<int>(r.integer("consecutive", 5, 1, 1000000));
    r.section("servo");
    st.servo_alpha = r.number("servo.alpha", 0.5, 0.0, 2.0, "(fraction of the stable gain)", true);
    st.servo_speed_fraction =
        r.number("servo.speed_fraction", 0.1, 0.0, 10.0, "(of s0 per contact period)", true);
    st.servo_inertial_cap = r.number("servo.inertial_cap", 0.0, 0.0, 10.0, "(inertial number; 0: off)");
    st.servo_interval = static_cast<int>(r.integer("servo.interval", 20, 1, 1000000));
    st.servo_band = r.number("servo.band", 0.5, 0.0, 100.0, "(relative stress error; 0: off)");
    st.approach_gap = r.number("approach_gap", 0.02, 0.0, 1e4, "um (0: no approach)");
  }
  r.reject_unknown();
  if (resolved) {
    *resolved = r.resolved();
    resolved->insert_or_assign("type", st.type);
    resolved->insert_or_assign("name", st.name);
  }
  return st;
}

void read_run_control_sections(const CaseReader& r, Case& c) {
  r.section("fidelity");
  c.fidelity.impact_barrier_ratio =
      r.number("fidelity.impact_barrier_ratio", 0.5, 0.0, 1e9, "(largest settling KE / smallest barrier)", true);
  c.fidelity.inertial_number = r.number("fidelity.inertial_number", 1e-3, 0.0, 10.0, "", true);
  c.fidelity.barriers = r.boolean("fidelity.barriers", true);
  r.section("checkpoint");
  c.checkpoint.interval_seconds = r.number("checkpoint.interval_seconds", 600.0, 0.0, 1e9, "s (wall clock)");
  c.checkpoint.exact_resume = r.boolean("checkpoint.exact_resume", true);
}

}  // namespace claydem
