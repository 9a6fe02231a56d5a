#include "analysis/analysis_config.hpp"

#include "case_reader.hpp"

namespace claydem {

void read_analysis_section(const CaseReader& r, AnalysisConfig& a) {
  r.section("analysis");
  a.enabled = r.boolean("analysis.enabled", false);
  a.interval_rows = static_cast<int>(r.integer("analysis.interval_rows", 1, 1, 1000000000));
  a.parallel_tolerance_deg = r.number("analysis.parallel_tolerance_deg", 2.0, 0.0, 90.0, "degrees");
  a.cohesive_separation = r.number("analysis.cohesive_separation", 0.002, 0.0, 1.0,
                                    "um (FF separation r0; 0.002 um is written 0.002)", true);
  a.ff_separation = r.string("analysis.ff_separation", std::string("paper"), {"paper", "mean"}) == "mean"
                        ? FFSeparation::kMean
                        : FFSeparation::kPaper;
  a.fit_min_size = static_cast<int>(r.integer("analysis.fit_min_size", 1, 1, 1000000000));
  a.fit_max_size = static_cast<int>(r.integer("analysis.fit_max_size", 0, 0, 1000000000));
  if (a.fit_max_size > 0 && a.fit_max_size < a.fit_min_size)
    r.fail("analysis.fit_max_size", "must be 0 (no upper limit) or >= analysis.fit_min_size (" +
                                        std::to_string(a.fit_min_size) + ")");
  a.fit_min_count = static_cast<int>(r.integer("analysis.fit_min_count", 1, 1, 1000000000));
}

AnalysisOptions analysis_options(const AnalysisConfig& a, double cutoff) {
  AnalysisOptions o;
  o.cutoff = cutoff;
  o.parallel_tolerance_deg = a.parallel_tolerance_deg;
  o.cohesive_separation = a.cohesive_separation;
  o.ff_separation = a.ff_separation;
  o.fit_min_size = a.fit_min_size;
  o.fit_max_size = a.fit_max_size;
  o.fit_min_count = a.fit_min_count;
  return o;
}

}  // namespace claydem
