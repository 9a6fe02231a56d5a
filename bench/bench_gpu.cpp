// Throughput benchmark at the paper's size (design section 7): dense stacks at solid fraction ~0.4 and a
// dilute random packing at 0.06 in a periodic box, 3628 platelets each (2.83 M spheres), every precision and
// reduction mode of the CUDA backend, optionally the CPU backend. Per mode it reports ms per full step
// (integration included), sphere-steps/s, pair evaluations/s, the share of time in neighbour rebuilds, the
// bytes a step must move against the copy bandwidth measured on the same card in the same run, and device
// memory; plus force differences against double/fixed and the run-to-run spread of repeated evaluations.
//
//   bench_gpu [--backend cuda|cpu|both] [--platelets N] [--steps N] [--warmup N] [--cpu-steps N]
//             [--configs dense,dilute] [--csv FILE]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "case.hpp"
#include "claydem/backend.hpp"
#include "scene.hpp"
#include "timestep.hpp"
#ifdef CLAYDEM_HAVE_CUDA
#include "cuda_api.hpp"
#endif

using namespace claydem;
using Clock = std::chrono::steady_clock;

namespace {

const char* kLaw = R"(
[law]
cutoff = 0.010
[law.FF]
A = 0.45
B = 0.02
ell = 0.0024
[law.EF]
A = 0.05
B = 0.002
ell = 0.0024
[law.EE]
A = 0.05
B = 0.002
ell = 0.0024
[law.FW]
A = 0.45
ell = 0.0024
[law.EW]
A = 0.05
ell = 0.0024
)";

struct Bench {
  std::string name;
  Case c;
  PlateletTemplate t;
  LawTable law;
  Scene scene;
  Dynamics dyn;
};

Bench make_bench(const std::string& which, int platelets) {
  Bench b;
  b.name = which;
  std::ostringstream os;
  os << "[run]\nname = \"bench-" << which << "\"\nseed = 3\n" << kLaw;
  const double vp = hexagon_prism_volume(1.0, 0.04);
  if (which == "dense") {
    // Columns of 20 parallel platelets at the FF gap, columns apart: solid fraction 0.4.
    os << "[scene]\nsource = \"stacks\"\nplatelets = " << platelets
       << "\nstack_height = 20\nstack_gap = 0.002\nsolid_fraction = 0.4\n";
  } else {
    const double L = std::cbrt(platelets * vp / 0.06);
    os << "[scene]\nsource = \"random\"\nplatelets = " << platelets << "\n[scene.periodic]\nlo = [0.0, 0.0, 0.0]\nhi = ["
       << L << ", " << L << ", " << L << "]\n";
  }
  b.c = read_case_string(os.str(), "<bench " + which + ">");
  b.t = make_template(b.c);
  b.law = make_law_table(b.c);
  b.scene = build_scene(b.c, b.t);
  b.dyn.dt = estimate_time_step(b.c, b.t, b.law).dt;
  // Dilute: settling under the demo's scaled gravity, so platelets move and lists get rebuilt.
  if (which == "dilute") b.dyn.gravity = {0, 0, -1e-5 * 1e4};
  return b;
}

BackendSetup setup_of(const Bench& b) { return backend_setup(b.c, b.t, b.law, b.scene); }

double max_rel_diff(const PlateletState& a, const PlateletState& b) {
  double d = 0, s = 0;
  for (int p = 0; p < a.count(); ++p) {
    d = std::max(d, norm(a.force[p] - b.force[p]));
    s = std::max(s, norm(a.force[p]));
  }
  return s > 0 ? d / s : 0;
}

struct Row {
  std::string config, mode, card;
  double ms = 0, sphere_steps = 0, platelet_steps = 0, pair_evals = 0, interacting = 0, rebuild_share = 0, rebuild_ms = 0;
  double step_mb = 0, floor_ms = 0, fraction = 0, mem_mb = 0, err = 0, spread = 0;
  long long rebuilds = 0, steps = 0;
};

void print_row(const Row& r) {
  std::printf("| %-6s | %-20s | %8.4f | %9.3e | %9.3e | %9.3e | %9.3e | %5.1f%% (%lld, %.2f ms each) | %7.1f | %6.4f | %5.1f%% | %7.0f | %8.1e | %8.1e |\n",
              r.config.c_str(), r.mode.c_str(), r.ms, r.sphere_steps, r.platelet_steps, r.pair_evals, r.interacting,
              100 * r.rebuild_share, r.rebuilds, r.rebuild_ms, r.step_mb, r.floor_ms, 100 * r.fraction, r.mem_mb,
              r.err, r.spread);
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  std::string backend = "both", configs = "dense,dilute", csv;
  int platelets = 3628, steps = 200, warmup = 20, cpu_steps = 3;
  double skin = 0;  // um; 0: the case default (neighbours.skin)
  // CLI11, as the claydem command line: a bad value is a clear error (exit 105 in CLI11's codes), not an abort.
  CLI::App app{"bench_gpu: throughput of the CUDA backend (and optionally the CPU backend) at the paper's size"};
  app.add_option("--backend", backend, "cuda, cpu or both")->check(CLI::IsMember({"cuda", "cpu", "both"}));
  app.add_option("--platelets", platelets, "platelets per configuration")->check(CLI::PositiveNumber);
  app.add_option("--steps", steps, "timed steps per mode")->check(CLI::PositiveNumber);
  app.add_option("--warmup", warmup, "untimed steps before timing")->check(CLI::NonNegativeNumber);
  app.add_option("--cpu-steps", cpu_steps, "timed steps of the CPU backend")->check(CLI::NonNegativeNumber);
  app.add_option("--configs", configs, "comma-separated configurations: dense, dilute");
  app.add_option("--skin", skin, "neighbour skin in um (0: the case default)")->check(CLI::NonNegativeNumber);
  app.add_option("--csv", csv, "also write the table to this CSV file");
  CLI11_PARSE(app, argc, argv);
  const bool want_gpu = backend != "cpu", want_cpu = backend != "cuda";
  std::vector<Row> rows;
  double bw = 0;
  std::string card = "cpu";
#ifdef CLAYDEM_HAVE_CUDA
  if (want_gpu && cuda_backend_available()) {
    card = cuda::device_name();
    bw = cuda::copy_bandwidth();
    std::printf("# card: %s; device-to-device copy bandwidth %.0f GB/s (read + write, cudaMemcpy of 1 GiB, best of 10)\n",
                card.c_str(), bw / 1e9);
  } else if (want_gpu) {
    std::printf("# no GPU visible: CUDA rows skipped\n");
  }
#else
  if (want_gpu) std::printf("# built without CUDA: CUDA rows skipped\n");
#endif
  std::printf("| config | path mode | ms/step | sphere-steps/s | platelet-steps/s | list evals/s | pairs/s | rebuilds (share) | MB/step | floor ms | of bw | dev MB | max dF vs first row | run-to-run |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  std::stringstream cs(configs);
  for (std::string which; std::getline(cs, which, ',');) {
    const auto tb = Clock::now();
    Bench b = make_bench(which, platelets);
    if (skin > 0) b.c.neighbours.skin = skin;  // list size against rebuild frequency
    const double nsph = static_cast<double>(b.scene.state.count()) * b.t.count();
    std::printf("# %s: %s; dt %.3e us; skin %g um; scene built in %.1f s\n", which.c_str(), b.scene.summary.c_str(),
                b.dyn.dt, b.c.neighbours.skin,
                std::chrono::duration<double>(Clock::now() - tb).count());
    PlateletState reference;
#ifdef CLAYDEM_HAVE_CUDA
    if (want_gpu && cuda_backend_available()) {
      // Rigid path double/fixed (plain and prefetching rows kernel), the sphere path double/fixed (the previous
      // design, same run: the baseline), then the atomic reductions and mixed precision.
      // CLAYDEM_BENCH_VARIANTS=N keeps the first N.
      struct Variant {
        bool rigid;
        cuda::Precision prec;
        cuda::Reduction red;
        bool prefetch = false;
        bool entries = false;
      };
      std::vector<Variant> variants = {{true, cuda::Precision::Double, cuda::Reduction::Fixed},
                                       {true, cuda::Precision::Double, cuda::Reduction::Fixed, true},
                                       {false, cuda::Precision::Double, cuda::Reduction::Fixed},
                                       {true, cuda::Precision::Double, cuda::Reduction::Fixed, false, true},
                                       {true, cuda::Precision::Double, cuda::Reduction::Atomic},
                                       {false, cuda::Precision::Double, cuda::Reduction::Atomic},
                                       {false, cuda::Precision::Mixed, cuda::Reduction::Fixed}};
      if (const char* e = std::getenv("CLAYDEM_BENCH_VARIANTS")) variants.resize(std::min<size_t>(variants.size(), std::stoul(e)));
      for (const Variant& var : variants) {
        {
          const auto prec = var.prec;
          const auto red = var.red;
          cuda::CudaOptions o = cuda::options_from_environment();  // CLAYDEM_GPU_PRUNE; modes set below
          o.precision = prec;
          o.reduction = red;
          o.rigid = var.rigid;
          o.rows_prefetch = var.prefetch;
          o.rows_entries = var.entries;
          size_t free0 = 0, total = 0;
          cuda::memory_info(free0, total);
          auto g = cuda::make_cuda_backend(o);
          g->initialize(setup_of(b), b.scene.state);
          PlateletState s0, s1;
          g->download(s0);
          // Run-to-run: the same state again (forced rebuild, re-sort), forces compared bitwise. The second
          // rebuild (buffers allocated) is the cost of one rebuild.
          const double ra = cuda::stats(*g).rebuild_seconds;
          g->upload(b.scene.state);
          const double r0 = cuda::stats(*g).rebuild_seconds - ra;
          g->download(s1);
          if (reference.count() == 0) reference = s0;
          Row r;
          r.config = which;
          r.mode = std::string(var.rigid ? (var.entries ? "rigid+entries " : var.prefetch ? "rigid+prefetch " : "rigid ") : "sphere ") + cuda::to_string(prec) +
                   "/" + cuda::to_string(red);
          r.card = card;
          r.err = max_rel_diff(reference, s0);
          r.spread = max_rel_diff(s0, s1);
          g->advance(warmup, b.dyn);
          cuda::reset_stats(*g);
          const auto t0 = Clock::now();
          g->advance(steps, b.dyn);  // ends synchronised
          const double sec = std::chrono::duration<double>(Clock::now() - t0).count();
          const cuda::CudaStats st = cuda::stats(*g);
          const StepReport rep = g->report();
          size_t free1 = 0;
          cuda::memory_info(free1, total);
          r.steps = steps;
          r.ms = 1e3 * sec / steps;
          r.sphere_steps = nsph * steps / sec;
          r.platelet_steps = static_cast<double>(b.scene.state.count()) * steps / sec;
          r.pair_evals = static_cast<double>(st.inner_entries) * steps / sec;
          r.interacting = static_cast<double>(rep.interacting_pairs) * steps / sec;
          r.rebuilds = st.rebuilds;
          r.rebuild_share = st.rebuild_seconds / sec;
          r.rebuild_ms = 1e3 * (st.rebuilds ? st.rebuild_seconds / st.rebuilds : r0);
          r.step_mb = st.step_bytes / 1e6;
          r.floor_ms = 1e3 * st.step_bytes / bw;
          r.fraction = r.floor_ms / r.ms;
          r.mem_mb = (free0 - free1) / 1e6;
          print_row(r);
          std::printf("#   %s: active spheres %lld, list cap %lld, list entries %lld (%.2f per sphere), pruned list "
                      "%lld (%.2f per sphere, %lld prunes), cells %lld, interacting pairs %lld, wall pairs %lld, "
                      "backend-held %.0f MB\n",
                      r.mode.c_str(), st.active_spheres, st.list_capacity, st.list_entries,
                      st.active_spheres ? double(st.list_entries) / st.active_spheres : 0.0, st.inner_entries,
                      st.active_spheres ? double(st.inner_entries) / st.active_spheres : 0.0, st.prunes, st.cells,
                      rep.interacting_pairs, rep.wall_pairs, st.device_bytes / 1e6);
          if (st.path == "rigid")
            std::printf("#   %s: platelet pairs %lld, rows %lld (the step read %lld), template pairs %lld (the step read "
                        "%lld, %.2f per row), longest row %lld, prunes %lld, batches %lld, replayed %lld; FP64 model "
                        "%.3g ops/step = %.1f TFLOP/s achieved\n",
                        r.mode.c_str(), st.platelet_pairs, st.rows, st.inner_rows, st.list_entries, st.inner_entries,
                        st.inner_rows ? double(st.inner_entries) / st.inner_rows : 0.0, st.list_capacity, st.prunes,
                        st.batches, st.replays, st.fp64_per_step, st.fp64_per_step * steps / sec / 1e12);
          rows.push_back(r);
        }
      }
    }
#endif
    if (want_cpu && cpu_steps > 0) {
      auto c = make_cpu_backend();
      c->initialize(setup_of(b), b.scene.state);
      PlateletState s0;
      c->download(s0);
      c->advance(1, b.dyn);
      const auto t0 = Clock::now();
      c->advance(cpu_steps, b.dyn);
      const double sec = std::chrono::duration<double>(Clock::now() - t0).count();
      const StepReport rep = c->report();
      Row r;
      r.config = which;
      r.mode = "cpu";
      r.card = "cpu";
      r.err = reference.count() ? max_rel_diff(reference, s0) : 0;
      r.steps = cpu_steps;
      r.ms = 1e3 * sec / cpu_steps;
      r.sphere_steps = nsph * cpu_steps / sec;
      r.platelet_steps = static_cast<double>(b.scene.state.count()) * cpu_steps / sec;
      r.pair_evals = 2.0 * rep.list_pairs * cpu_steps / sec;
      r.interacting = static_cast<double>(rep.interacting_pairs) * cpu_steps / sec;
      r.rebuilds = rep.rebuilds;
      print_row(r);
      rows.push_back(r);
    }
  }
  if (!csv.empty()) {
    std::ofstream f(csv);
    f << "config,mode,card,ms_per_step,sphere_steps_per_s,platelet_steps_per_s,list_evals_per_s,pairs_per_s,rebuilds,rebuild_share,"
         "rebuild_ms,step_MB,floor_ms,fraction_of_bw,device_MB,max_dF_vs_double_fixed,run_to_run,copy_bw_GBs\n";
    for (const auto& r : rows)
      f << r.config << "," << r.mode << "," << r.card << "," << r.ms << "," << r.sphere_steps << "," << r.platelet_steps
        << "," << r.pair_evals
        << "," << r.interacting << "," << r.rebuilds << "," << r.rebuild_share << "," << r.rebuild_ms << ","
        << r.step_mb << "," << r.floor_ms << "," << r.fraction << "," << r.mem_mb << "," << r.err << "," << r.spread
        << "," << bw / 1e9 << "\n";
  }
  return 0;
}
