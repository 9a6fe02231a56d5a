// Run outputs: HDF5 snapshots of platelet states and the columnar time series (CSV flushed row by row,
// and an HDF5 copy rewritten atomically at every flush).
#pragma once
#include <map>
#include <string>
#include <vector>

#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

struct Snapshot {
  PlateletState state;
  std::vector<Wall> walls;
  Box box;
  long long step = 0;
  double time = 0;  // us
  std::string stage;
  std::string case_name;
};

// Layout: /platelets/{id, pos, quat, vel, angmom, force, torque} (n, n x 3, n x 4 ...),
// /walls/{type, point, normal, radius, speed} and attribute "names", /box/{lo, hi, periodic},
// root attributes step, time, stage, case.
// Every snapshot also carries /render, what run.xdmf shows in ParaView: /render/platelets/normal (n x 3, the
// body z axis in the world frame), each wall as a small surface mesh /render/walls/<name>/{points (m x 3),
// quads (k x 4, point indices)} (a plane as one quadrilateral spanning the scene, a cylinder as 48 quads),
// and, when `spheres` is given (the run's template), every sphere: /render/spheres/{pos (float, N x 3),
// radius, kind, platelet}.
void write_snapshot_h5(const std::string& path, const Snapshot& s, const PlateletTemplate* spheres = nullptr);
Snapshot read_snapshot_h5(const std::string& path);
void write_template_h5(const std::string& path, const PlateletTemplate& t);

// Rewrites RUN_DIR/run.xdmf (atomically): a temporal collection over every snapshot_*.h5 in the directory, in
// file-name order, each at its simulated time (time_us), holding the platelets (points with id, velocity,
// force, normal), each wall's mesh and, when the snapshot has them, the spheres. Called after each snapshot;
// it reads the snapshots' own dimensions, so a resumed run's series is complete.
void write_run_xdmf(const std::string& run_dir);

class SeriesWriter {
 public:
  SeriesWriter() = default;
  // `comment`: lines written above the CSV's header row (each starting with '#'); readers skip '#' lines.
  SeriesWriter(std::string csv_path, std::string h5_path, std::vector<std::string> columns, bool append = false,
               const std::string& comment = "");
  void add_row(const std::vector<double>& values);
  // Rewrites the HDF5 copy (atomic); the CSV is flushed on every row.
  void flush_h5() const;
  const std::vector<std::string>& columns() const { return columns_; }
  size_t rows() const { return data_.empty() ? 0 : data_[0].size(); }
  const std::vector<double>& column(const std::string& name) const;

 private:
  std::string csv_, h5_;
  std::vector<std::string> columns_;
  std::vector<std::vector<double>> data_;
};

}  // namespace claydem
