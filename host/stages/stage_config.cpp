#include "stages/stage_config.hpp"

#include "stages/stage_type.hpp"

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
  st.type = sr.string("type", std::nullopt, stage_type_names());
  const StageType& type = stage_type(st.type);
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
  st.local_damping = r.number("local_damping", type.default_local_damping(), 0.0, 1.0,
                              "(Cundall coefficient; the paper loads with 0.02)", false, true);
  st.viscous_damping = r.number("viscous_damping", 0.0, 0.0, 1e6, "1/us");
  st.gravity = r.boolean("gravity", true);
  // The type's own keys: host/stages/<type>_stage.cpp.
  type.read_keys(r, st);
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
