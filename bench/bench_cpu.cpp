// CPU throughput benchmark (issue 2): a dilute configuration (random platelets at solid fraction 0.06 in a
// periodic box) and a dense one (stacks of parallel platelets 0.002 um apart, random rotation about the
// normal, solid fraction 0.4, periodic), each >= 125 platelets, run for N steps with 1 and 2 threads.
//
// Reports sphere-steps/s (all spheres of all platelets x steps / wall time), platelet-steps/s, pair
// evaluations/s (list entries, pruned entries the pair loop reads, and interacting pairs per step), neighbours
// per sphere, the platelet pairs of the list, the share of time in list rebuilds, the bytes of the buffers a
// step touches (CpuBackend::step_bytes), the backend's buffer bytes and the process RSS, and the per-phase time
// split. The same configurations can be
// written as poses CSV + template CSV (--write-config DIR) and read back (--poses/--template), so other codes
// can run the same work. See bench/README.md for how to read the table.
#include <omp.h>
#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "claydem/cpu_api.hpp"
#include "case.hpp"
#include "config_io.hpp"
#include "reference_forces.hpp"
#include "scene.hpp"
#include "timestep.hpp"

using namespace claydem;

namespace {

// The law of the embedded demo (FF near F_A = -10 nN at r0 = 0.002 um); B of FF/FW from the command line.
std::string law_toml(double ff_B) {
  return fmt::format(R"([law]
alpha = 6
beta = 5
k = 1000.0
r_logistic = 0.004
cutoff = 0.010
[law.FF]
A = 0.45
B = {0}
ell = 0.0024
[law.EF]
A = 0.05
ell = 0.0024
[law.EE]
A = 0.05
ell = 0.0024
[law.FW]
A = 0.45
B = {0}
ell = 0.0024
[law.EW]
A = 0.05
ell = 0.0024
)",
                     ff_B);
}

std::string dilute_case(int platelets, double fraction, double ff_B) {
  const double vp = hexagon_prism_volume(1.0, 0.04);
  const double L = std::cbrt(platelets * vp / fraction);
  return fmt::format(R"([run]
name = "bench_dilute"
seed = 11
[platelet]
diameter = 1.0
thickness = 0.04
{}
[scene]
source = "random"
platelets = {}
min_separation = 0.004
[scene.periodic]
lo = [0.0, 0.0, 0.0]
hi = [{:.17g}, {:.17g}, {:.17g}]
[physics]
gravity = 0.0
)",
                     law_toml(ff_B), platelets, L, L, L);
}

std::string dense_case(int columns, int height, double fraction, double ff_B) {
  return fmt::format(R"([run]
name = "bench_dense"
seed = 12
[platelet]
diameter = 1.0
thickness = 0.04
{}
[scene]
source = "stacks"
platelets = {}
stack_height = {}
stack_gap = 0.002
solid_fraction = {}
[physics]
gravity = 0.0
)",
                     law_toml(ff_B), columns * height, height, fraction);
}

std::string file_case(const std::string& poses, const std::string& tmpl, double ff_B) {
  return fmt::format(R"([run]
name = "bench_file"
[platelet]
template_file = "{}"
{}
[scene]
source = "file"
poses_file = "{}"
[physics]
gravity = 0.0
)",
                     tmpl, law_toml(ff_B), poses);
}

struct Config {
  std::string name;
  Case c;
  PlateletTemplate tmpl;
  LawTable law;
  Scene scene;
  double dt = 0;
};

Config make_config(const std::string& name, const std::string& toml) {
  Config k;
  k.name = name;
  k.c = read_case_string(toml, "<bench " + name + ">");
  k.tmpl = make_template(k.c);
  k.law = make_law_table(k.c);
  k.scene = build_scene(k.c, k.tmpl);
  k.dt = estimate_time_step(k.c, k.tmpl, k.law).dt;
  return k;
}

// Random velocities: every platelet gets speed v in a random direction and angular speed v / R about a random
// axis, with v chosen so that a free platelet would move skin/2 in `drift_steps` steps (0: start at rest).
void give_velocities(Config& k, int drift_steps, std::uint64_t seed) {
  if (drift_steps <= 0) return;
  const double v = 0.5 * k.c.neighbours.skin / (drift_steps * k.dt);
  const double R = k.tmpl.bounding_radius;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 1.0);
  auto unit = [&]() {
    Vec3 d{g(rng), g(rng), g(rng)};
    return (1.0 / norm(d)) * d;
  };
  PlateletState& s = k.scene.state;
  for (int p = 0; p < s.count(); ++p) {
    s.vel[p] = v * unit();
    const Vec3 w_world = (v / R) * unit();
    const Vec3 wb = transpose_mul(rotation_matrix(s.quat[p]), w_world);
    s.angmom[p] = {k.tmpl.inertia.x * wb.x, k.tmpl.inertia.y * wb.y, k.tmpl.inertia.z * wb.z};
  }
}

double cpu_seconds() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

// The law as a LAMMPS pair_style table (one section per sphere-pair class, FF EF EE), tabulated against the
// centre distance d = r + r_i + r_j from the separation clamp r_min to the cutoff: energy law_energy(r),
// force law_force(r) (LAMMPS: positive = repulsive, as here). Radii taken from the template (largest of
// each kind).
void write_lammps_table(const std::string& path, const PlateletTemplate& t, const LawTable& law, int n) {
  double rad[2] = {0, 0};
  for (int i = 0; i < t.count(); ++i) rad[t.kind[i]] = std::max(rad[t.kind[i]], t.radius[i]);
  const char* names[3] = {"FF", "EF", "EE"};
  const double rsum[3] = {2 * rad[kFace], rad[kFace] + rad[kEdge], 2 * rad[kEdge]};
  std::ostringstream o;
  o.precision(12);
  o << "# claydem law (bench_cpu --write-config): centre distance (um), energy (fJ), force (nN)\n\n";
  for (int c = 0; c < 3; ++c) {
    const double lo = rsum[c] + law.shape.r_min, hi = rsum[c] + law.shape.cutoff;
    o << names[c] << "\nN " << n << " R " << lo << " " << hi << "\n\n";
    for (int i = 0; i < n; ++i) {
      const double d = lo + (hi - lo) * i / (n - 1);
      const double r = std::min(d - rsum[c], law.shape.cutoff * (1 - 1e-12));
      o << i + 1 << " " << d << " " << law_energy(law.cls[c], law.shape, r) << " " << law_force(law.cls[c], law.shape, r)
        << "\n";
    }
    o << "\n";
  }
  std::ofstream(path) << o.str();
}

double rss_mb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return 0;
}

BackendSetup setup_of(const Config& k, int threads) { return backend_setup(k.c, k.tmpl, k.law, k.scene, threads); }

// Largest force / torque difference against the brute-force oracle, relative to the largest |F| / |T|.
struct CheckResult {
  double force = 0, torque = 0;
};
CheckResult check_against_reference(const Config& k, const PlateletState& s, int threads) {
  auto b = cpu::make_backend(BackendOptions{});
  b->initialize(setup_of(k, threads), s);
  b->compute_forces();
  PlateletState out;
  b->download(out);
  const ReferenceForces ref = reference_forces(k.tmpl, k.law, s, k.scene.box, k.scene.walls);
  double fmax = 0, tmax = 0, df = 0, dtq = 0;
  for (int p = 0; p < s.count(); ++p) {
    fmax = std::max(fmax, norm(ref.force[p]));
    tmax = std::max(tmax, norm(ref.torque[p]));
    df = std::max(df, norm(out.force[p] - ref.force[p]));
    dtq = std::max(dtq, norm(out.torque[p] - ref.torque[p]));
  }
  return {fmax > 0 ? df / fmax : df, tmax > 0 ? dtq / tmax : dtq};
}

struct Result {
  std::string config;
  int platelets = 0, threads = 0, steps = 0;
  long long spheres = 0;
  double seconds = 0, cpu = 0;
  StepReport report;
  cpu::PhaseTimes times;
  double memory_mb = 0, rss = 0, step_bytes = 0;
  long long rebuilds = 0, prunes = 0, loop_entries = 0, plate_pairs = 0, plate_pairs_touching = 0;
};

Result run_once(const Config& k, int threads, int steps, bool prune) {
  BackendOptions opt;
  if (!prune) opt.modes["cpu.prune"] = "false";
  auto bp = cpu::make_backend(opt);
  Backend& b = *bp;
  b.initialize(setup_of(k, threads), k.scene.state);
  Dynamics dyn;
  dyn.dt = k.dt;
  b.advance(5, dyn);  // warm-up: first forces, page faults
  const long long rb0 = b.report().rebuilds, pr0 = cpu::stats(b).prunes;
  cpu::reset_stats(b);
  const double c0 = cpu_seconds();
  const auto t0 = std::chrono::steady_clock::now();
  b.advance(steps, dyn);
  const auto t1 = std::chrono::steady_clock::now();
  const double c1 = cpu_seconds();
  Result r;
  r.config = k.name;
  r.platelets = k.scene.state.count();
  r.spheres = static_cast<long long>(r.platelets) * k.tmpl.count();
  r.threads = threads;
  r.steps = steps;
  r.seconds = std::chrono::duration<double>(t1 - t0).count();
  r.cpu = c1 - c0;
  const cpu::CpuStats st = cpu::stats(b);
  r.times = st.times;
  r.report = b.report();
  r.rebuilds = r.report.rebuilds - rb0;
  r.prunes = st.prunes - pr0;
  r.loop_entries = st.loop_entries;
  r.plate_pairs = st.candidate_pairs;
  r.plate_pairs_touching = st.pairs_with_entries;
  r.step_bytes = static_cast<double>(st.step_bytes);
  r.memory_mb = st.memory_bytes / 1048576.0;
  r.rss = rss_mb();
  if (!std::isfinite(r.report.kinetic_energy)) throw std::runtime_error(k.name + ": the run diverged");
  return r;
}

std::string sci(double v) { return fmt::format("{:.2e}", v); }

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"claydem CPU throughput benchmark (issue 2)"};
  std::vector<std::string> configs{"dense", "dilute"};
  std::vector<int> threads{1, 2};
  int steps = 1000, repeat = 3, drift_steps = 500, dilute_n = 125, dense_columns = 9, dense_height = 14;
  double ff_B = 0.0, dilute_fraction = 0.06, dense_fraction = 0.4;
  std::string poses, tmpl, write_dir;
  bool check = false, no_run = false, no_prune = false;
  app.add_option("--config", configs, "configurations to run: dense, dilute (default both)");
  app.add_option("--poses", poses, "run a configuration from a poses CSV instead (needs --template)");
  app.add_option("--template", tmpl, "template CSV for --poses");
  app.add_option("--threads", threads, "thread counts (default 1 2)");
  app.add_option("--steps", steps, "timed steps per run (default 1000)");
  app.add_option("--repeat", repeat, "runs per (config, threads); the best is reported (default 3)");
  app.add_option("--drift-steps", drift_steps,
                 "random initial velocities: a free platelet moves skin/2 in this many steps (0: at rest; default 500)");
  app.add_option("--ff-B", ff_B, "B of the FF and FW laws, nN (default 0: no logistic term)");
  app.add_option("--dilute-platelets", dilute_n, "platelets of the dilute configuration (default 125)");
  app.add_option("--dilute-fraction", dilute_fraction, "solid fraction of the dilute configuration (default 0.06)");
  app.add_option("--dense-columns", dense_columns, "stacks of the dense configuration (default 9)");
  app.add_option("--dense-height", dense_height, "platelets per stack of the dense configuration (default 14)");
  app.add_option("--dense-fraction", dense_fraction, "solid fraction of the dense configuration (default 0.4)");
  app.add_option("--write-config", write_dir,
                 "write <DIR>/<config>_poses.csv, <DIR>/template.csv, <DIR>/<config>_info.txt (dt, mass, ...) and "
                 "<DIR>/lammps_table.txt (the law as a LAMMPS pair table)");
  app.add_flag("--check", check, "compare forces and torques against the brute-force oracle before and after the runs");
  app.add_flag("--no-run", no_run, "only build (and write / check) the configurations");
  app.add_flag("--no-prune", no_prune, "switch the per-pair pruning off (the pair loop reads the full list)");
  CLI11_PARSE(app, argc, argv);

  std::vector<Config> cfgs;
  try {
    if (!poses.empty()) {
      if (tmpl.empty()) throw std::runtime_error("--poses needs --template");
      cfgs.push_back(make_config(std::filesystem::path(poses).stem().string(), file_case(poses, tmpl, ff_B)));
    } else {
      for (const auto& n : configs) {
        if (n == "dense") cfgs.push_back(make_config("dense", dense_case(dense_columns, dense_height, dense_fraction, ff_B)));
        else if (n == "dilute") cfgs.push_back(make_config("dilute", dilute_case(dilute_n, dilute_fraction, ff_B)));
        else throw std::runtime_error("--config: unknown configuration '" + n + "' (dense, dilute)");
      }
    }
  } catch (const std::exception& e) {
    std::cerr << "bench_cpu: " << e.what() << "\n";
    return 2;
  }

  std::cout << "# claydem bench_cpu\n\n";
  for (auto& k : cfgs) {
    std::cout << fmt::format("- {}: {} platelets x {} spheres ({} face, {} edge) = {} spheres; {}; dt {:.4e} us\n",
                             k.name, k.scene.state.count(), k.tmpl.count(), k.tmpl.count_kind(kFace),
                             k.tmpl.count_kind(kEdge), static_cast<long long>(k.scene.state.count()) * k.tmpl.count(),
                             k.scene.summary, k.dt);
    if (!write_dir.empty()) {
      std::filesystem::create_directories(write_dir);
      write_poses_csv(write_dir + "/" + k.name + "_poses.csv", k.scene.state,
                      k.scene.box.any_periodic() ? &k.scene.box : nullptr);
      write_template_csv(write_dir + "/template.csv", k.tmpl);
      write_lammps_table(write_dir + "/lammps_table.txt", k.tmpl, k.law, 20000);
      std::ofstream info(write_dir + "/" + k.name + "_info.txt");
      info << fmt::format("dt_us {:.17g}\nskin_um {}\ncutoff_um {}\nmass_pg {:.17g}\ninertia_pg_um2 {:.17g} {:.17g} {:.17g}\n",
                          k.dt, k.c.neighbours.skin, k.law.shape.cutoff, k.tmpl.mass, k.tmpl.inertia.x,
                          k.tmpl.inertia.y, k.tmpl.inertia.z);
    }
    give_velocities(k, drift_steps, 99);
  }
  if (!write_dir.empty()) std::cout << "- configurations written to " << write_dir << "\n";
  std::cout << fmt::format("- initial velocities: {}\n- steps per run {}, best of {} runs; machine: {} hardware threads\n\n",
                           drift_steps > 0 ? fmt::format("random, a free platelet drifts skin/2 in {} steps", drift_steps)
                                           : std::string("at rest"),
                           steps, repeat, omp_get_num_procs());

  if (check) {
    for (const auto& k : cfgs)
      for (int th : threads) {
        const CheckResult c = check_against_reference(k, k.scene.state, th);
        std::cout << fmt::format("check {} threads {}: max |dF|/max|F| {:.2e}, max |dT|/max|T| {:.2e}\n", k.name, th,
                                 c.force, c.torque);
      }
  }
  if (no_run) return 0;

  std::vector<Result> best;
  for (const auto& k : cfgs)
    for (int th : threads) {
      Result b;
      for (int i = 0; i < repeat; ++i) {
        Result r = run_once(k, th, steps, !no_prune);
        if (i == 0 || r.seconds < b.seconds) b = r;
      }
      best.push_back(b);
      std::cerr << fmt::format("{} threads {}: {:.3f} s wall, {:.3f} s CPU (best run)\n", k.name, th, b.seconds, b.cpu);
    }

  std::cout << "| config | platelets | spheres | threads | steps/s | sphere-steps/s | platelet-steps/s | list pairs/step | "
               "interacting pairs/step | pair-loop entries/step (pruned list) | list pair evals/s | interacting evals/s | "
               "pair-loop evals/s | neighbours/sphere (list, interacting) | platelet pairs (with entries) | active platelets | "
               "rebuilds, prunes | rebuild share | bytes/step | backend MB | RSS MB | CPU s / wall s |\n"
               "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : best) {
    const double sps = r.steps / r.seconds;
    const double lp = static_cast<double>(r.report.list_pairs), ip = static_cast<double>(r.report.interacting_pairs);
    const double le = static_cast<double>(r.loop_entries);
    std::cout << fmt::format("| {} | {} | {} | {} | {:.0f} | {} | {} | {} | {} | {} | {} | {} | {} | {:.2f}, {:.2f} | {} ({}) | {} | {}, {} | {:.1f}% | {} | {:.1f} | {:.0f} | {:.2f} |\n",
                             r.config, r.platelets, r.spheres, r.threads, sps, sci(sps * r.spheres), sci(sps * r.platelets),
                             sci(lp), sci(ip), sci(le), sci(lp * sps), sci(ip * sps), sci(le * sps), 2 * lp / r.spheres,
                             2 * ip / r.spheres, r.plate_pairs, r.plate_pairs_touching, r.report.active_platelets,
                             r.rebuilds, r.prunes, 100 * r.times.rebuild / r.seconds, sci(r.step_bytes), r.memory_mb,
                             r.rss, r.cpu / r.seconds);
  }
  std::cout << "\nTime per phase (share of the timed run):\n\n"
               "| config | threads | check | rebuild | poses | pairs (and per-pair prunes) | walls | reduce | integrate | other |\n"
               "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : best) {
    const auto& t = r.times;
    const double other =
        r.seconds - (t.check + t.rebuild + t.positions + t.prune + t.pairs + t.walls + t.reduce + t.integrate);
    auto pc = [&](double v) { return fmt::format("{:.1f}%", 100 * v / r.seconds); };
    std::cout << fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n", r.config, r.threads,
                             pc(t.check), pc(t.rebuild), pc(t.positions), pc(t.pairs), pc(t.walls),
                             pc(t.reduce), pc(t.integrate), pc(other));
  }

  if (check) {
    // After the runs the configurations have moved and lists were rebuilt: compare the state of one more run.
    for (const auto& k : cfgs) {
      auto b = cpu::make_backend(BackendOptions{});
      b->initialize(setup_of(k, threads.back()), k.scene.state);
      Dynamics dyn;
      dyn.dt = k.dt;
      b->advance(std::min(steps, 2000), dyn);
      PlateletState s;
      b->download(s);
      for (int th : threads) {
        const CheckResult c = check_against_reference(k, s, th);
        std::cout << fmt::format("check {} after {} steps, threads {}: max |dF|/max|F| {:.2e}, max |dT|/max|T| {:.2e}\n",
                                 k.name, std::min(steps, 2000), th, c.force, c.torque);
      }
    }
  }
  return 0;
}
