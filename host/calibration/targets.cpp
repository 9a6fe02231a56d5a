// Platelet-level targets: paper Table 1, validation, and user target files.
#include <cmath>
#include <fmt/format.h>

#include "calibration/calibration.hpp"
#include "case_reader.hpp"

namespace claydem::calib {

std::vector<std::string> paper_case_ids() { return {"A", "B", "C", "D", "E", "F"}; }

CaseTargets paper_targets(const std::string& id) {
  // Table 1 (nN): FF F_A, FF F_R, EF F_A, EF F_R, EE F_A, EE F_R. r0 = 0.002 um for every class.
  struct Row {
    const char* id;
    const char* name;
    double v[6];
  };
  static const Row rows[] = {
      {"A", "alkaline", {-10, 1, -0.5, 0.05, -0.5, 0.05}},
      {"B", "acidic", {-10, 1, -0.5, 0, -0.5, 0.05}},
      {"C", "acidic x0.1", {-1, 0.1, -0.05, 0, -0.05, 0.005}},
      {"D", "acidic x10", {-100, 10, -5, 0, -5, 0.5}},
      {"E", "increased attraction", {-200, 10, -10, 0, -10, 0.5}},
      {"F", "increased repulsion", {-100, 50, -5, 0, -5, 2.5}},
  };
  for (const Row& r : rows) {
    if (id != r.id) continue;
    CaseTargets t;
    t.name = r.id;
    t.description = r.name;
    const double r0 = 0.002;
    t.cls[0] = {r0, r.v[0], r.v[1]};  // FF
    t.cls[1] = {r0, r.v[2], r.v[3]};  // EF
    t.cls[2] = {r0, r.v[4], r.v[5]};  // EE
    t.cls[3] = t.cls[0];              // FW behaves like FF
    t.cls[4] = t.cls[1];              // EW behaves like EF
    return t;
  }
  throw CalibrationError("unknown paper case '" + id + "': expected one of A, B, C, D, E, F (Table 1)");
}

void validate_targets(const CaseTargets& t, const LawShape& shape) {
  for (int k = 0; k < kNumLawClasses; ++k) {
    const ClassTargets& c = t.cls[k];
    const std::string where = fmt::format("targets '{}', class {}", t.name, kLawClassNames[k]);
    if (!std::isfinite(c.r0) || !std::isfinite(c.F_A) || !std::isfinite(c.F_R))
      throw CalibrationError(where + ": r0, F_A and F_R must be finite numbers");
    if (c.F_A >= 0)
      throw CalibrationError(fmt::format("{}: F_A = {} nN must be negative (the attractive minimum)", where, c.F_A));
    if (c.F_R < 0)
      throw CalibrationError(
          fmt::format("{}: F_R = {} nN must be >= 0 (the long-range repulsive maximum; 0 for none)", where, c.F_R));
    if (c.r0 <= 0)
      throw CalibrationError(fmt::format("{}: r0 = {} um must be positive (the equilibrium separation)", where, c.r0));
    if (c.r0 >= shape.cutoff)
      throw CalibrationError(fmt::format("{}: r0 = {} um must be below the law's cutoff {} um (no force beyond it)",
                                         where, c.r0, shape.cutoff));
  }
}

CaseTargets read_targets_file(const std::string& path) {
  toml::table root;
  try {
    root = toml::parse_file(path);
  } catch (const toml::parse_error& e) {
    throw CaseError(fmt::format("{}:{}:{}: {}", path, e.source().begin.line, e.source().begin.column,
                                std::string(e.description())));
  }
  CaseReader r(root, path);
  CaseTargets t;
  t.name = r.string("name", std::string("custom"));
  t.description = r.string("description", std::string());
  for (int k = 0; k < kNumLawClasses; ++k) {
    const std::string sec = kLawClassNames[k];
    if ((k == 3 || k == 4) && !r.has(sec)) {
      t.cls[k] = t.cls[k == 3 ? 0 : 1];  // FW like FF, EW like EF
      continue;
    }
    r.section(sec);
    ClassTargets& c = t.cls[k];
    // Ranges are wide on purpose: the physics checks (and their messages) are validate_targets'.
    c.r0 = r.number(sec + ".r0", 0.002, -1e3, 1e3, "um");
    c.F_A = r.number(sec + ".F_A", std::nullopt, -1e12, 1e12, "nN");
    c.F_R = r.number(sec + ".F_R", 0.0, -1e12, 1e12, "nN");
  }
  r.reject_unknown();
  return t;
}

}  // namespace claydem::calib
