// The [analysis] case section: what a run computes while it runs, and the defaults `claydem analyze` uses.
//
//   [analysis]
//   enabled = true                 # contact counts per class at every series row -> RUN_DIR/contacts.csv
//   interval_rows = 1              # analyse every n-th series row
//   parallel_tolerance_deg = 2.0   # a mixed contact is FF when the platelets are parallel within this
//   cohesive_separation = 0.002    # um, r0: FF contacts at or below it are cohesive (form stacks)
//   ff_separation = "paper"        # "paper": shorter centre-to-mid-plane distance less t; "mean": of both
//   fit_min_size = 1               # fractal fit of N(>=L): sizes fit_min_size <= L ...
//   fit_max_size = 0               # ... <= fit_max_size (0: up to the largest) ...
//   fit_min_count = 1              # ... where at least this many bodies have size >= L (1: every size)
#pragma once
#include "analysis/analysis.hpp"

namespace claydem {

class CaseReader;

struct AnalysisConfig {
  bool enabled = false;
  int interval_rows = 1;
  double parallel_tolerance_deg = 2.0;
  double cohesive_separation = 0.002;
  FFSeparation ff_separation = FFSeparation::kPaper;
  int fit_min_size = 1;
  int fit_max_size = 0;
  int fit_min_count = 1;
};

// Reads [analysis] (all keys optional, typed and range-checked; unknown keys are left to reject_unknown()).
void read_analysis_section(const CaseReader& r, AnalysisConfig& a);
// Options for analyze(): the case's analysis settings and the law's cutoff (um).
AnalysisOptions analysis_options(const AnalysisConfig& a, double cutoff);

}  // namespace claydem
