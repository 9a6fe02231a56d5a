// The [analysis] case section: what a run computes while it runs, and the defaults `claydem analyze` uses.
//
//   [analysis]
//   enabled = true                 # contact counts per class at every series row -> RUN_DIR/contacts.csv
//   interval_rows = 1              # analyse every n-th series row
//   parallel_tolerance_deg = 2.0   # a mixed contact is FF when the platelets are parallel within this
//   cohesive_separation = 0.002    # um, r0: FF contacts at or below it are cohesive (form stacks)
//   fit_min_size = 1               # fractal fit of N(>=L): sizes L >= fit_min_size ...
//   fit_min_count = 2              # ... where at least this many bodies have size >= L
#pragma once
#include "analysis/analysis.hpp"

namespace claydem {

class CaseReader;

struct AnalysisConfig {
  bool enabled = false;
  int interval_rows = 1;
  double parallel_tolerance_deg = 2.0;
  double cohesive_separation = 0.002;
  int fit_min_size = 1;
  int fit_min_count = 2;
};

// Reads [analysis] (all keys optional, typed and range-checked; unknown keys are left to reject_unknown()).
void read_analysis_section(const CaseReader& r, AnalysisConfig& a);
// Options for analyze(): the case's analysis settings and the law's cutoff (um).
AnalysisOptions analysis_options(const AnalysisConfig& a, double cutoff);

}  // namespace claydem
