// `claydem analyze RUN_DIR [--snapshot K]`: recomputes the particle-scale analysis of stored snapshots.
// `claydem analyze --poses P.csv --template T.csv|T.h5 | --case C.toml [--box ...]`: the same analysis of any
// configuration in the exchange formats, with no dynamics (no step is taken).
// `claydem analyze --synthetic N --solid-fraction F`: times the analysis on a generated configuration.
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <random>

#include <omp.h>

#include <fmt/format.h>

#include "analysis/analysis_io.hpp"
#include "case.hpp"
#include "commands.hpp"
#include "config_io.hpp"
#include "scene.hpp"

namespace claydem {

namespace fs = std::filesystem;

namespace {

struct AnalyzeArgs {
  std::string run_dir, out_dir, spheres = "auto";
  int snapshot = -1;
  int threads = 0;
  double cutoff = 0, tolerance = -1, r0 = 0;
  std::string poses, template_file, case_file, ff_separation;
  std::vector<double> box;
  double template_mass = 0;
  int fit_min_size = 0, fit_max_size = -1, fit_min_count = 0;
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

void apply_overrides(const AnalyzeArgs& a, AnalysisOptions& o) {
  o.threads = a.threads;
  if (a.cutoff > 0) o.cutoff = a.cutoff;
  if (a.tolerance >= 0) o.parallel_tolerance_deg = a.tolerance;
  if (a.r0 > 0) o.cohesive_separation = a.r0;
  if (!a.ff_separation.empty()) o.ff_separation = a.ff_separation == "mean" ? FFSeparation::kMean : FFSeparation::kPaper;
  if (a.fit_min_size > 0) o.fit_min_size = a.fit_min_size;
  if (a.fit_max_size >= 0) o.fit_max_size = a.fit_max_size;
  if (a.fit_min_count > 0) o.fit_min_count = a.fit_min_count;
  if (o.fit_max_size > 0 && o.fit_max_size < o.fit_min_size)
    throw std::runtime_error(fmt::format("analyze: --fit-max-size {} is below the fit's smallest size {}", o.fit_max_size,
                                         o.fit_min_size));
}

void print_result(const std::string& stem, const AnalysisResult& r, const AnalysisOptions& o) {
  fmt::print("{}: {} platelets, FF {} EF {} EE {} FW {} EW {}, cohesive {} (FF separation: {}), stacks {}, free {}, "
             "bodies {}, Z {:.2f}, Z_body {:.2f}, {}  ({:.2f} s)\n",
             stem, r.platelets, r.count[0], r.count[1], r.count[2], r.count[3], r.count[4], r.cohesive_ff,
             ff_separation_name(o.ff_separation), r.stacks, r.free_platelets, r.bodies, r.coordination,
             r.body_coordination, describe_fit(r.fractal), r.seconds);
}

// A configuration in the exchange formats: the poses are in the frame of the template file; a CSV template is
// moved into its body frame (as a run does) and the poses with it, so every sphere stays where the files say.
int run_analyze_poses(const AnalyzeArgs& a) {
  if (a.template_file.empty() == a.case_file.empty())
    throw std::runtime_error("analyze --poses: give exactly one of --template FILE (.csv or claydem's .h5) or --case CASE.toml");
  PosesFile pf = read_poses_csv(a.poses);
  Snapshot snap;
  snap.state = pf.state;
  snap.stage = "poses";
  snap.time = NAN;
  PlateletTemplate t;
  AnalysisOptions o;
  std::string frame_note;
  std::optional<Box> box_from_case;
  if (!a.case_file.empty()) {
    const Case c = read_case_file(a.case_file);
    t = make_template(c);
    o = analysis_options(c.analysis, c.law_shape.cutoff);
    snap.walls = make_container_walls(c.scene.container);
    snap.case_name = c.name;
    frame_note = template_frame_note(t, c.template_file);
    if (pf.box && a.box.empty()) {
      // The same rule as a run: the file's box must agree with the case's geometry.
      Case cf = c;
      cf.scene.poses_file = a.poses;
      check_poses_box(cf, *pf.box);
    }
    if (c.scene.periodic.enabled) {
      Box b;
      b.lo = c.scene.periodic.lo;
      b.hi = c.scene.periodic.hi;
      for (int k = 0; k < 3; ++k) b.periodic[k] = c.scene.periodic.axes[k];
      box_from_case = b;
    }
  } else {
    const bool h5 = fs::path(a.template_file).extension() == ".h5";
    if (h5) {
      t = read_template_h5(a.template_file);  // claydem's own: already in its body frame, all variants
      frame_note = "template " + a.template_file + " (claydem template.h5, body frame as written)";
    } else {
      t = read_template_csv(a.template_file);
      // The mass does not enter the analysis; the default prism's mass keeps the printed inertia meaningful.
      finalize_external_template(t, a.template_mass > 0 ? a.template_mass : 2.6 * hexagon_prism_volume(1.0, 0.04));
      frame_note = template_frame_note(t, a.template_file);
    }
  }
  poses_from_file_frame(t, snap.state);
  std::string box_note = "no periodic box";
  if (!a.box.empty()) {
    if (a.box.size() != 6) throw std::runtime_error("analyze --box: needs 6 numbers xlo xhi ylo yhi zlo zhi");
    Box b;
    b.lo = {a.box[0], a.box[2], a.box[4]};
    b.hi = {a.box[1], a.box[3], a.box[5]};
    for (int k = 0; k < 3; ++k) {
      b.periodic[k] = true;
      if (!((&b.hi.x)[k] > (&b.lo.x)[k])) throw std::runtime_error("analyze --box: hi must exceed lo on every axis");
    }
    auto same = [](const Box& x, const Box& y) {
      for (int k = 0; k < 3; ++k) {
        const double L = (&x.hi.x)[k] - (&x.lo.x)[k];
        if (x.periodic[k] != y.periodic[k] || std::fabs((&x.lo.x)[k] - (&y.lo.x)[k]) > 1e-12 * L ||
            std::fabs((&x.hi.x)[k] - (&y.hi.x)[k]) > 1e-12 * L)
          return false;
      }
      return true;
    };
    std::vector<std::pair<const Box*, std::string>> others;
    if (pf.box) others.emplace_back(&*pf.box, a.poses + " '# box' line");
    if (box_from_case) others.emplace_back(&*box_from_case, a.case_file + " [scene.periodic]");
    for (const auto& [other, what] : others)
      if (!same(b, *other))
        throw std::runtime_error(fmt::format(
            "analyze --box {} {} {} {} {} {} disagrees with the {} box {} {} {} {} {} {}; make them equal or drop one",
            b.lo.x, b.hi.x, b.lo.y, b.hi.y, b.lo.z, b.hi.z, what, other->lo.x, other->hi.x, other->lo.y, other->hi.y,
            other->lo.z, other->hi.z));
    snap.box = b;
    box_note = "periodic box from --box";
  } else if (pf.box) {
    snap.box = *pf.box;
    box_note = "periodic box from the '# box' line of " + a.poses;
  } else if (box_from_case) {
    snap.box = *box_from_case;
    box_note = "periodic box from [scene.periodic] of " + a.case_file;
  }
  apply_overrides(a, o);
  const std::string stem = fs::path(a.poses).stem().string();
  const std::string out = a.out_dir.empty() ? (fs::path(a.poses).parent_path() / (stem + "_analysis")).string() : a.out_dir;
  fmt::print("{}: {}; {}\n", a.poses, frame_note, box_note);
  if (snap.box.any_periodic())
    fmt::print("  box x [{}, {}] y [{}, {}] z [{}, {}] um\n", snap.box.lo.x, snap.box.hi.x, snap.box.lo.y, snap.box.hi.y,
               snap.box.lo.z, snap.box.hi.z);
  const AnalysisResult r = analyze(t, o, snap.state, snap.walls, snap.box);
  WriteOptions w;
  w.spheres = a.spheres == "on" || (a.spheres == "auto" && snap.state.count() <= 500);
  write_analysis_files(out, stem, snap, t, o, r, w);
  RunInputs in;
  in.options = o;
  std::string text;
  for (const auto& c : summary_columns()) text += (text.empty() ? "" : ",") + c;
  text += "\n";
  std::string line;
  for (const auto& c : summary_row(stem, snap, r, in)) line += (line.empty() ? "" : ",") + c;
  write_file_atomic(out + "/summary.csv", text + line + "\n");
  print_result(stem, r, o);
  fmt::print("no dynamics: the configuration was analysed as read (positions in the outputs are centres of mass)\n");
  fmt::print("wrote {}\n", out);
  return 0;
}

int run_analyze(const AnalyzeArgs& a) {
  if (!a.poses.empty()) return run_analyze_poses(a);
  if (a.synthetic > 0) {
    TemplateParams tp;
    const PlateletTemplate t = make_hexagonal_platelet(tp);
    AnalysisOptions o;
    apply_overrides(a, o);
    const Snapshot s = synthetic_snapshot(t, a);
    const auto t0 = std::chrono::steady_clock::now();
    const AnalysisResult r = analyze(t, o, s.state, s.walls, s.box);
    const double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    fmt::print("synthetic: {} platelets ({} spheres each), periodic cube {:.3f} um, solid fraction {}, stack height {}\n",
               r.platelets, t.count(), s.box.hi.x, a.solid_fraction, a.stack_height);
    fmt::print("contacts FF {} EF {} EE {} (cohesive {}, FF separation: {}), stacks {}, free {}, coordination {:.3f}, {}\n",
               r.count[0], r.count[1], r.count[2], r.cohesive_ff, ff_separation_name(o.ff_separation), r.stacks,
               r.free_platelets, r.coordination, describe_fit(r.fractal));
    fmt::print("analysis time {:.3f} s with {} threads\n", sec, a.threads > 0 ? a.threads : omp_get_max_threads());
    if (!a.out_dir.empty()) {
      WriteOptions w;
      w.spheres = a.spheres == "on";
      write_analysis_files(a.out_dir, "synthetic", s, t, o, r, w);
    }
    return 0;
  }
  if (a.run_dir.empty()) throw std::runtime_error("analyze: give RUN_DIR, or --poses FILE with --template FILE or --case CASE (or --synthetic N)");
  RunInputs in = load_run_inputs(a.run_dir);
  apply_overrides(a, in.options);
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
    print_result(stem, r, in.options);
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
  cmd->add_option("--poses", a->poses,
                  "analyse this poses CSV (id,x,y,z,qw,qx,qy,qz, frame of the template file) instead of a run; no dynamics");
  cmd->add_option("--template", a->template_file, "with --poses: template CSV (x,y,z,radius,kind, any frame) or claydem's template.h5");
  cmd->add_option("--template-mass", a->template_mass, "with --template CSV: pg (printed only; the analysis does not use it)");
  cmd->add_option("--case", a->case_file,
                  "with --poses: take template, container walls, periodic box and [analysis] from this case instead");
  cmd->add_option("--box", a->box, "with --poses: periodic box xlo xhi ylo yhi zlo zhi (um); must agree with the file's box line")
      ->expected(6);
  cmd->add_option("--ff-separation", a->ff_separation,
                  "paper (shorter centre-to-mid-plane distance, less t) or mean (of both directions); default analysis.ff_separation")
      ->check(CLI::IsMember({"paper", "mean"}));
  cmd->add_option("--fit-min-size", a->fit_min_size, "fractal fit: smallest stack size L (override analysis.fit_min_size)");
  cmd->add_option("--fit-max-size", a->fit_max_size, "fractal fit: largest stack size L, 0 = the largest present (override analysis.fit_max_size)");
  cmd->add_option("--fit-min-count", a->fit_min_count, "fractal fit: sizes with N(>=L) >= this (override analysis.fit_min_count)");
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
