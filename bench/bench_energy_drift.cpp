// What the step size costs in energy (issue 11: "energy drift" of the speed options time.dt, time.factor and the
// stages' dt_scale). A case's law and template, platelets in stacks (periodic, the stacks scene) given random
// velocities and spins, no damping, no gravity, no walls: velocity Verlet with the DLM rotation splitting keeps
// the total energy E = kinetic + potential bounded, so |E - E0| measures the step's error. Each step multiple of
// the case's step (--factors, e.g. 1 = the loading step of dt_scale 1, 3 = the quick preset's compress dt_scale,
// 8 = its settle dt_scale) runs the same simulated time; reported: the largest |E - E0| and the fitted secular
// drift over the run, both relative to the peak kinetic energy, and where a run blew up.
//   build/bench/bench_energy_drift --case cases/ci/B.toml --factors 0.5 1 2 4 8 --time 2.0
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include "claydem/cpu_api.hpp"
#include "case.hpp"
#include "energy_trace.hpp"
#include "scene.hpp"
#include "timestep.hpp"

using namespace claydem;

namespace {

struct Outcome {
  double factor = 0, dt = 0, seconds = 0;
  long long steps = 0;
  EnergyTrace e;  // max |E - E0|, drift, peak KE and pairs, where it stopped
};

// Energy every `samples`-th of the run; a run whose energy leaves 100 x its scale (or turns non-finite) stops.
Outcome run_factor(const Case& c, const PlateletTemplate& t, const LawTable& law, const Scene& sc, double dt,
                   double factor, double sim_time, int samples, int threads) {
  Outcome o;
  o.factor = factor;
  o.dt = dt * factor;
  o.steps = std::max<long long>(samples, std::llround(sim_time / o.dt));
  const long long every = std::max<long long>(1, o.steps / samples);
  auto bp = cpu::make_backend(BackendOptions{});
  bp->initialize(backend_setup(c, t, law, sc, threads), sc.state);
  Dynamics dyn;
  dyn.dt = o.dt;  // no gravity, no damping: a conservative system
  const auto t0 = std::chrono::steady_clock::now();
  o.e = trace_energy(*bp, dyn, o.steps, every, 100.0);
  o.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return o;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"energy error of the step size: undamped platelets in stacks, several multiples of a case's step"};
  std::string case_file = "cases/ci/B.toml", csv;
  std::vector<double> factors{0.5, 1, 2, 4, 8};
  double sim_time = 2.0, speed = 0.01, gap = 0.003, fraction = 0.3;
  int platelets = 30, height = 5, samples = 400, threads = 1;
  unsigned seed = 7;
  app.add_option("--case", case_file, "case whose law, template and step are used (default cases/ci/B.toml)");
  app.add_option("--factors", factors, "multiples of the case's step (default 0.5 1 2 4 8)");
  app.add_option("--time", sim_time, "simulated time of every run, us (default 2.0)");
  app.add_option("--speed", speed, "rms speed of the platelets, um/us; spins of speed / radius (default 0.01)");
  app.add_option("--platelets", platelets, "platelets (default 30)");
  app.add_option("--stack-height", height, "platelets per stack (default 5)");
  app.add_option("--stack-gap", gap, "surface gap in a stack, um (default 0.003: off the FF well, so stacks ring)");
  app.add_option("--solid-fraction", fraction, "solid fraction of the periodic box (default 0.3)");
  app.add_option("--samples", samples, "energy samples per run (default 400)");
  app.add_option("--threads", threads, "threads (default 1)");
  app.add_option("--seed", seed, "seed of the velocities (default 7)");
  app.add_option("--csv", csv, "also write the table as CSV here");
  CLI11_PARSE(app, argc, argv);
  try {
    const Case c = read_case_file(
        case_file, {"scene.source=\"stacks\"", fmt::format("scene.platelets={}", platelets),
                    fmt::format("scene.stack_height={}", height), fmt::format("scene.stack_gap={}", gap),
                    fmt::format("scene.solid_fraction={}", fraction), "physics.gravity=0.0",
                    "scene.container.type=\"none\""});
    const PlateletTemplate t = make_template(c);
    const LawTable law = make_law_table(c);
    Scene sc = build_scene(c, t);
    const double dt = c.time.dt ? *c.time.dt : estimate_time_step(c, t, law).dt;
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> g(0.0, 1.0);
    const double s3 = speed / std::sqrt(3.0), w3 = s3 / t.bounding_radius;
    for (int p = 0; p < sc.state.count(); ++p) {
      sc.state.vel[p] = {s3 * g(rng), s3 * g(rng), s3 * g(rng)};
      sc.state.angmom[p] = {t.inertia.x * w3 * g(rng), t.inertia.y * w3 * g(rng), t.inertia.z * w3 * g(rng)};
    }
    fmt::print("case {} (its law, template and step {:.4g} us), {} platelets in stacks of {} at gap {} um, periodic, "
               "solid fraction {}; rms speed {} um/us; undamped, no gravity, no walls; {} us simulated per run; "
               "{} thread(s)\n\n",
               case_file, dt, sc.state.count(), height, gap, fraction, speed, sim_time, threads);
    fmt::print("| step x | dt (us) | steps | max abs(E - E0) / KE_peak | fitted drift over the run / KE_peak | "
               "peak interacting pairs | wall s | outcome |\n| --- | --- | --- | --- | --- | --- | --- | --- |\n");
    std::ofstream out;
    if (!csv.empty()) {
      out.open(csv);
      out << "factor,dt_us,steps,steps_done,max_dev_rel,drift_rel,peak_ke_fJ,peak_pairs,wall_s,blew_up\n";
    }
    for (double f : factors) {
      const Outcome o = run_factor(c, t, law, sc, dt, f, sim_time, samples, threads);
      const std::string outcome = o.e.blew_up ? fmt::format("**blew up** after {} steps ({:.3g} us)", o.e.steps_done,
                                                          o.e.steps_done * o.dt)
                                            : "bounded";
      fmt::print("| {} | {:.3g} | {} | {:.2e} | {:+.2e} | {} | {:.1f} | {} |\n", f, o.dt, o.steps,
                 o.e.max_dev / o.e.peak_ke, o.e.drift / o.e.peak_ke, o.e.peak_pairs, o.seconds, outcome);
      std::fflush(stdout);
      if (out)
        out << f << "," << o.dt << "," << o.steps << "," << o.e.steps_done << "," << o.e.max_dev / o.e.peak_ke << ","
            << o.e.drift / o.e.peak_ke << "," << o.e.peak_ke << "," << o.e.peak_pairs << "," << o.seconds << ","
            << (o.e.blew_up ? 1 : 0) << "\n";
    }
  } catch (const std::exception& e) {
    std::cerr << "bench_energy_drift: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
