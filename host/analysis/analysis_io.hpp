// Analysis outputs and the inputs `claydem analyze` needs from a run directory.
//
// Per analysed snapshot RUN_DIR/analysis/<stem>.* where <stem> is the snapshot's name (snapshot_0003_settle):
//   <stem>.contacts.csv       a,b,class,pairs,ff,ef_a,ef_b,ee,angle_deg,min_gap_um,ff_separation_um,cohesive
//   <stem>.wall_contacts.csv  platelet,wall,wall_name,class,pairs,face,edge,angle_deg,min_gap_um
//   <stem>.platelets.csv      index,id,x,y,z,nx,ny,nz,stack,stack_size,contacts,wall_contacts
//   <stem>.stack_sizes.csv    L,N_eq,N_ge (bodies: a free platelet is a body of size 1)
//   <stem>.json               everything scalar, the fractal fit and the FF separation histogram
//   <stem>.h5 + <stem>.xdmf   ParaView: platelets (points with normal, stack id) and, when written, every
//                             sphere (points with radius, kind, platelet, stack id): open the .xdmf
// and RUN_DIR/analysis/summary.csv, one row per analysed snapshot with the run's series values at that step.
#pragma once
#include <string>
#include <vector>

#include "analysis/analysis.hpp"
#include "output.hpp"

namespace claydem {

struct Case;

// Template, options and series of a run directory. Options come from case.resolved.toml (law.cutoff and the
// [analysis] section, with their defaults); a template from template.h5, else template.csv.
struct RunInputs {
  std::string dir;
  PlateletTemplate tmpl;
  AnalysisOptions options;
  std::vector<std::string> series_columns;
  std::vector<std::vector<double>> series_rows;
  double prism_volume = 0;  // um^3, for the record
};
RunInputs load_run_inputs(const std::string& run_dir);
// The template of a run directory that has template.csv and no template.h5: every jittered variant, rebuilt from
// its case.resolved.toml and checked against the CSV (which holds variant 0 only); throws when that cannot be done.
PlateletTemplate run_template_from_csv(const std::string& run_dir);
PlateletTemplate read_template_h5(const std::string& path);

// Snapshot files of a run, in order (snapshot_NNNN_<stage>.h5).
std::vector<std::string> list_snapshots(const std::string& run_dir);

struct WriteOptions {
  bool spheres = true;  // also write every sphere into <stem>.h5 (large for full-size runs)
  double histogram_bin = 0.0002;  // um, FF separation histogram bin
};
// Writes every per-snapshot file listed above into `out_dir` (created if needed).
void write_analysis_files(const std::string& out_dir, const std::string& stem, const Snapshot& snap,
                          const PlateletTemplate& t, const AnalysisOptions& o, const AnalysisResult& r,
                          const WriteOptions& w);

// summary.csv: header and one row. `series` values are taken from the series row nearest the snapshot's step.
std::vector<std::string> summary_columns();
std::vector<std::string> summary_row(const std::string& stem, const Snapshot& snap, const AnalysisResult& r,
                                     const RunInputs& in);

// During a run (issue 5 hook in the run driver): appends one row of contact counts per class, cohesive
// contacts, stacks, bodies and coordination to `csv_path` (writing the header first when the file is new).
void append_contacts_row(const std::string& csv_path, const Case& c, const PlateletTemplate& t,
                         const PlateletState& s, const std::vector<Wall>& walls, const Box& box, long long step,
                         double time, int stage_index);

}  // namespace claydem
