// `claydem analyze RUN_DIR [--snapshot K]`: recomputes the particle-scale analysis of stored snapshots.
// `claydem analyze --synthetic N --solid-fraction F`: times the analysis on a generated configuration.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <random>

#include <omp.h>

#include <fmt/format.h>

#include "analysis/analysis_io.hpp"
#include "case.hpp"
#include "commands.hpp"

namespace claydem {

namespace fs = std::filesystem;

namespace {

struct AnalyzeArgs {
  std::string run_dir, out_dir, spheres = "auto";
  int snapshot = -1;
  int threads = 0;
  double cutoff = 0, tolerance = -1, r0 = 0;
  int synthetic = 0;
  double solid_fraction = 0.3;
  int stack_height = 0;
  unsigned seed = 1;
};

// Random platelets in a periodic cube (overlaps allowed: a worst case for the narrow phase), or, with
// stack_height > 0, columns of parallel platelets 0.002 um apart with random orientations per column.
Snapshot synthetic_snapshot(const PlateletTemplate& t, const AnalyzeArgs& a) {
  Snapshot s;
  const double vol = a.synthetic * hexagon_prism_volume(1.0, t.thickness) / a.solid_fraction;
  const double L = std::cbrt(vol);
  s.box.lo = {0, 0, 0};
  s.box.hi = {L, L, L};
  s.box.periodic[0] = s.box.periodic[1] = s.box.periodic[2] = true;
  std::mt19937_64 rng(a.seed);
  std::uniform_real_distribution<double> u(0, 1);
  auto random_quat = [&]() {
    const double u1 = u(rng), u2 = u(rng), u3 = u(rng);
    return Quat{std::sqrt(1 - u1) * std::sin(2 * M_PI * u2), std::sqrt(1 - u1) * std::cos(2 * M_PI * u2),
                std::sqrt(u1) * std::sin(2 * M_PI * u3), std::sqrt(u1) * std::cos(2 * M_PI * u3)};
  };
  while (s.state.count() < a.synthetic) {
    const Vec3 c{u(rng) * L, u(rng) * L, u(rng) * L};
    const Quat q = random_quat();
    const int h = a.stack_height > 0 ? a.stack_height : 1;
    const Vec3 nrm = body_normal(q);
    for (int k = 0; k < h && s.state.count() < a.synthetic; ++k) {
      Vec3 p = c + (k * (t.thickness + 0.002)) * nrm;
      p = {p.x - L * std::floor(p.x / L), p.y - L * std::floor(p.y / L), p.z - L * std::floor(p.z / L)};
      s.state.add(p, q);
    }
  }
  s.stage = "synthetic";
  s.case_name = "synthetic";
  return s;
}

int run_analyze(const AnalyzeArgs& a) {
  if (a.synthetic > 0) {
    TemplateParams tp;
    const PlateletTemplate t = make_hexagonal_platelet(tp);
    AnalysisOptions o;
    o.threads = a.threads;
    if (a.cutoff > 0) o.cutoff = a.cutoff;
    const Snapshot s = synthetic_snapshot(t, a);
    const auto t0 = std::chrono::steady_clock::now();
    const AnalysisResult r = analyze(t, o, s.state, s.walls, s.box);
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    fmt::print("synthetic: {} platelets ({} spheres each), periodic cube {:.3f} um, solid fraction {}, stack height {}\n",
               r.platelets, t.count(), s.box.hi.x, a.solid_fraction, a.stack_height);
    fmt::print("contacts FF {} EF {} EE {} (cohesive {}), stacks {}, free {}, coordination {:.3f}\n", r.count[0], r.count[1],
               r.count[2], r.cohesive_ff, r.stacks, r.free_platelets, r.coordination);
    fmt::print("analysis time {:.3f} s with {} threads\n", sec, a.threads > 0 ? a.threads : omp_get_max_threads());
    if (!a.out_dir.empty()) {
      WriteOptions w;
      w.spheres = a.spheres == "on";
      write_analysis_files(a.out_dir, "synthetic", s, t, o, r, w);
    }
    return 0;
  }
  if (a.run_dir.empty()) throw std::runtime_error("analyze: give RUN_DIR (or --synthetic N)");
  RunInputs in = load_run_inputs(a.run_dir);
  in.options.threads = a.threads;
  if (a.cutoff > 0) in.options.cutoff = a.cutoff;
  if (a.tolerance >= 0) in.options.parallel_tolerance_deg = a.tolerance;
  if (a.r0 > 0) in.options.cohesive_separation = a.r0;
  auto snaps = list_snapshots(a.run_dir);
  if (snaps.empty()) throw std::runtime_error(a.run_dir + ": no snapshot_*.h5 files to analyse");
  if (a.snapshot >= 0) {
    const std::string want = fmt::format("snapshot_{:04d}_", a.snapshot);
    std::vector<std::string> keep;
    for (const auto& p : snaps)
      if (fs::path(p).filename().string().rfind(want, 0) == 0) keep.push_back(p);
    if (keep.empty()) throw std::runtime_error(fmt::format("{}: no snapshot number {}", a.run_dir, a.snapshot));
    snaps = keep;
  }
  const std::string out = a.out_dir.empty() ? a.run_dir + "/analysis" : a.out_dir;
  fs::create_directories(out);
  // summary.csv keeps one row per snapshot: rows of snapshots not analysed now are kept.
  const std::string summary = out + "/summary.csv";
  std::map<std::string, std::string> rows;
  {
    std::ifstream in_sum(summary);
    std::string line;
    bool header = true;
    while (std::getline(in_sum, line)) {
      if (header) { header = false; continue; }
      rows[line.substr(0, line.find(','))] = line;
    }
  }
  for (const auto& path : snaps) {
    const Snapshot snap = read_snapshot_h5(path);
    const AnalysisResult r = analyze(in.tmpl, in.options, snap.state, snap.walls, snap.box);
    WriteOptions w;
    w.spheres = a.spheres == "on" || (a.spheres == "auto" && snap.state.count() <= 500);
    const std::string stem = fs::path(path).stem().string();
    write_analysis_files(out, stem, snap, in.tmpl, in.options, r, w);
    std::string line;
    for (const auto& c : summary_row(stem, snap, r, in)) line += (line.empty() ? "" : ",") + c;
    rows[stem] = line;
    fmt::print("{}: {} platelets, FF {} EF {} EE {} FW {} EW {}, cohesive {}, stacks {}, free {}, bodies {}, Z {:.2f}, "
               "Z_body {:.2f}, D {:.2f} +- {:.2f}  ({:.2f} s)\n",
               stem, r.platelets, r.count[0], r.count[1], r.count[2], r.count[3], r.count[4], r.cohesive_ff, r.stacks,
               r.free_platelets, r.bodies, r.coordination, r.body_coordination, r.fractal.D, r.fractal.D_stderr,
               r.seconds);
  }
  std::string text;
  for (const auto& c : summary_columns()) text += (text.empty() ? "" : ",") + c;
  text += "\n";
  for (const auto& [k, v] : rows) text += v + "\n";
  std::ofstream(summary) << text;
  fmt::print("wrote {}\n", out);
  return 0;
}

}  // namespace

void add_analyze_command(CLI::App& app) {
  auto a = std::make_shared<AnalyzeArgs>();
  CLI::App* cmd = app.add_subcommand(
      "analyze", "Contacts by class, stacks, coordination, stack sizes and FF separations of a run's snapshots");
  cmd->add_option("run_dir", a->run_dir, "run directory (holds template.h5/.csv, case.resolved.toml, snapshot_*.h5)");
  cmd->add_option("--snapshot", a->snapshot, "analyse only snapshot number K (snapshot_K_*.h5); default: all");
  cmd->add_option("--out", a->out_dir, "output folder (default RUN_DIR/analysis)");
  cmd->add_option("--threads", a->threads, "OpenMP threads (0: default)");
  cmd->add_option("--spheres", a->spheres, "write every sphere for ParaView: auto (<= 500 platelets), on, off")
      ->check(CLI::IsMember({"auto", "on", "off"}));
  cmd->add_option("--cutoff", a->cutoff, "um, override law.cutoff of the case");
  cmd->add_option("--parallel-tolerance", a->tolerance, "degrees, override analysis.parallel_tolerance_deg");
  cmd->add_option("--r0", a->r0, "um, override analysis.cohesive_separation");
  cmd->add_option("--synthetic", a->synthetic, "time the analysis on N generated platelets instead of a run");
  cmd->add_option("--solid-fraction", a->solid_fraction, "synthetic: solid fraction of the periodic cube");
  cmd->add_option("--stack-height", a->stack_height, "synthetic: columns of this many parallel platelets");
  cmd->add_option("--seed", a->seed, "synthetic: random seed");
  cmd->callback([a]() {
    const int rc = run_analyze(*a);
    if (rc) throw CLI::RuntimeError(rc);
  });
}

}  // namespace claydem
