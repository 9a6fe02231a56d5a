// GPU backend against the CPU backend (the reference). Every test here is named GPUBackend.* (ctest label
// gpu): without a GPU they skip, and with CLAYDEM_REQUIRE_GPU=1 a missing GPU is a failure, so GPU coverage
// cannot vanish silently on a GPU machine.
#include <gtest/gtest.h>

#include "test_helpers.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <iostream>
#include <numeric>
#include <random>
#include <string>
#include <vector>

#include "case.hpp"
#include "claydem/backend.hpp"
#include "scene.hpp"
#include "simulation.hpp"
#include "stages/servo.hpp"
#include "timestep.hpp"
#ifdef CLAYDEM_HAVE_CUDA
#include "cuda_api.hpp"
#endif

using namespace claydem;

namespace {

bool gpu_required() {
  const char* e = std::getenv("CLAYDEM_REQUIRE_GPU");
  return e && std::string(e) == "1";
}

#define CLAYDEM_NEED_GPU()                                                                          \
  do {                                                                                              \
    if (!cuda_backend_available()) {                                                                \
      if (gpu_required()) FAIL() << "CLAYDEM_REQUIRE_GPU=1 but no CUDA backend/GPU is available";    \
      GTEST_SKIP() << "no GPU (set CLAYDEM_REQUIRE_GPU=1 to make this a failure)";                   \
    }                                                                                               \
  } while (0)

// Dense stacks with every law term on (B > 0 in every class) and distinct classes.
std::string dense_case(int platelets, int stack_height) {
  return R"(
[run]
name = "gpu-dense"
seed = 11
[law]
cutoff = 0.010
[law.FF]
A = 0.45
B = 0.02
ell = 0.0024
[law.EF]
A = 0.05
B = 0.002
ell = 0.0022
[law.EE]
A = 0.06
B = 0.003
ell = 0.0026
[law.FW]
A = 0.40
B = 0.015
ell = 0.0025
[law.EW]
A = 0.055
B = 0.0025
ell = 0.0021
[scene]
source = "stacks"
stack_gap = 0.002
platelets = )" + std::to_string(platelets) + "\nstack_height = " + std::to_string(stack_height) + "\n";
}

struct Config {
  Case c;
  PlateletTemplate t;
  LawTable law;
  Scene scene;
};

// Stacks, each platelet shifted and tilted a little so that net forces are far from zero and edge spheres
// meet faces (EF pairs), optionally with in-plane velocities and spins so that lists get rebuilt.
Config make_dense(int platelets, int stack_height, bool moving) {
  Config k;
  k.c = read_case_string(dense_case(platelets, stack_height), "<gpu test>");
  k.t = make_template(k.c);
  k.law = make_law_table(k.c);
  k.scene = build_scene(k.c, k.t);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  PlateletState& s = k.scene.state;
  for (int p = 0; p < s.count(); ++p) {
    s.pos[p] += Vec3{0.02 * u(rng), 0.02 * u(rng), 0.0002 * u(rng)};
    const double a = 2 * M_PI * 0.5 * (u(rng) + 1);
    s.quat[p] = normalized(quat_from_axis_angle({std::cos(a), std::sin(a), 0.0}, 0.001 * u(rng)) * s.quat[p]);
    if (moving) {
      s.vel[p] = {0.1 * u(rng), 0.1 * u(rng), 0.002 * u(rng)};
      s.angmom[p] = {0, 0, k.t.inertia.z * 0.1 * u(rng)};
    }
  }
  return k;
}

BackendSetup setup_of(const Config& k) { return backend_setup(k.c, k.t, k.law, k.scene); }

// Takes the columns out of their periodic box and puts them between two platens (0.0025 um below the lowest
// platelet, top_gap above the highest, the top one moving down at top_speed) inside a cylinder that just
// touches the outermost spheres.
void enclose(Config& k, double top_gap, double top_speed) {
  const PlateletState& s = k.scene.state;
  k.scene.box = Box{};
  double zlo = 1e300, zhi = -1e300, cx = 0, cy = 0, rho = 0;
  for (int p = 0; p < s.count(); ++p) {
    zlo = std::min(zlo, s.pos[p].z);
    zhi = std::max(zhi, s.pos[p].z);
    cx += s.pos[p].x / s.count();
    cy += s.pos[p].y / s.count();
  }
  for (int p = 0; p < s.count(); ++p)
    for (int i = 0; i < k.t.count(); ++i) {
      const Vec3 x = s.pos[p] + rotate(s.quat[p], k.t.offset[i]);
      rho = std::max(rho, std::hypot(x.x - cx, x.y - cy) + k.t.radius[i]);
    }
  const double half = 0.5 * k.t.thickness;
  Wall bottom{"bottom", WallType::Plane, {0, 0, zlo - half - 0.0025}, {0, 0, 1}, 0, 0};
  Wall top{"top", WallType::Plane, {0, 0, zhi + half + top_gap}, {0, 0, -1}, 0, top_speed};
  Wall side{"side", WallType::CylinderInside, {cx, cy, 0}, {0, 0, 1}, rho + 0.003, 0};
  k.scene.walls = {bottom, top, side};
}

std::unique_ptr<Backend> gpu(int mode) {
#ifdef CLAYDEM_HAVE_CUDA
  cuda::CudaOptions o;
  o.precision = (mode & 1) ? cuda::Precision::Mixed : cuda::Precision::Double;
  o.reduction = (mode & 2) ? cuda::Reduction::Atomic : cuda::Reduction::Fixed;
  o.rigid = true;  // the rigid path in double precision; mixed precision runs the sphere path
  return cuda::make_cuda_backend(o);
#else
  (void)mode;
  return nullptr;

#endif
}
const char* mode_name(int mode) {
  static const char* n[4] = {"double/fixed", "mixed/fixed", "double/atomic", "mixed/atomic"};
  return n[mode];
}

struct Diff {
  double force = 0, torque = 0;  // max |difference| / max |CPU value| over platelets
};
Diff compare(const PlateletState& cpu, const PlateletState& gpu) {
  double df = 0, dt = 0, sf = 0, st = 0;
  std::vector<int> at(cpu.count());
  for (int p = 0; p < gpu.count(); ++p) at[gpu.id[p]] = p;
  for (int p = 0; p < cpu.count(); ++p) {
    const int q = at[cpu.id[p]];
    df = std::max(df, norm(cpu.force[p] - gpu.force[q]));
    dt = std::max(dt, norm(cpu.torque[p] - gpu.torque[q]));
    sf = std::max(sf, norm(cpu.force[p]));
    st = std::max(st, norm(cpu.torque[p]));
  }
  return {df / sf, dt / st};
}

}  // namespace

TEST(GPUBackend, ForcesAndTorquesMatchCpuOnDenseStacks) {
  CLAYDEM_NEED_GPU();
  const Config k = make_dense(120, 10, false);
  auto cpu = make_cpu_backend();
  cpu->initialize(setup_of(k), k.scene.state);
  PlateletState sc;
  cpu->download(sc);
  const StepReport rc = cpu->report();
  const double ec = cpu->potential_energy();
  ASSERT_GT(rc.interacting_pairs, 100000) << "the configuration must be dense";
  for (int mode = 0; mode < 4; ++mode) {
    auto g = gpu(mode);
    g->initialize(setup_of(k), k.scene.state);
    PlateletState sg;
    g->download(sg);
    const StepReport rg = g->report();
    const double eg = g->potential_energy();
    const Diff d = compare(sc, sg);
    const double de = std::fabs(eg - ec) / std::fabs(ec);
    std::cout << "[gpu agreement] dense stacks, " << k.scene.state.count() << " platelets, " << rc.interacting_pairs
              << " pairs, " << mode_name(mode) << ": force " << d.force << ", torque " << d.torque << ", energy " << de
              << " (relative to the largest CPU value)\n";
    const bool dbl = (mode & 1) == 0;
    const double tol = dbl ? 1e-10 : 2e-4;  // mixed: float distance and law, ~1e-5 measured
    EXPECT_LT(d.force, tol) << mode_name(mode);
    EXPECT_LT(d.torque, tol) << mode_name(mode);
    EXPECT_LT(de, dbl ? 1e-10 : 2e-4) << mode_name(mode);
    if (dbl) EXPECT_EQ(rg.interacting_pairs, rc.interacting_pairs) << mode_name(mode);
    EXPECT_EQ(rg.active_platelets, rc.active_platelets);
    EXPECT_NEAR(rg.sum_contact_force, rc.sum_contact_force, (dbl ? 1e-10 : 2e-4) * rc.sum_contact_force);
  }
}

TEST(GPUBackend, WallForcesMatchCpu) {
  CLAYDEM_NEED_GPU();
  // 3 x 3 columns of 12 between two platens and inside a cylinder that just touches the outermost spheres.
  Config k = make_dense(108, 12, false);
  const PlateletState& s = k.scene.state;
  enclose(k, 0.0025, 0.0);
  auto cpu = make_cpu_backend();
  cpu->initialize(setup_of(k), s);
  PlateletState sc;
  cpu->download(sc);
  const StepReport rc = cpu->report();
  ASSERT_GT(rc.wall_pairs, 1000);
  for (int mode : {0, 2}) {
    auto g = gpu(mode);
    g->initialize(setup_of(k), s);
    PlateletState sg;
    g->download(sg);
    const StepReport rg = g->report();
    const Diff d = compare(sc, sg);
    std::cout << "[gpu agreement] walls, " << rc.wall_pairs << " wall pairs, " << mode_name(mode) << ": force "
              << d.force << ", torque " << d.torque << "\n";
    EXPECT_LT(d.force, 1e-10);
    EXPECT_LT(d.torque, 1e-10);
    EXPECT_EQ(rg.wall_pairs, rc.wall_pairs);
    for (size_t w = 0; w < 3; ++w) {
      EXPECT_NEAR(rg.wall_normal[w], rc.wall_normal[w], 1e-10 * std::fabs(rc.wall_normal[w]) + 1e-9) << w;
      EXPECT_LT(norm(rg.wall_force[w] - rc.wall_force[w]), 1e-10 * std::fabs(rc.wall_normal[w]) + 1e-9) << w;
    }
  }
}

TEST(GPUBackend, ResortingChangesNoResult) {
  CLAYDEM_NEED_GPU();
  const Config k = make_dense(120, 10, false);
  // The same platelets in another order: other sphere order within cells, other list order.
  PlateletState perm;
  std::vector<int> order(k.scene.state.count());
  std::iota(order.begin(), order.end(), 0);
  std::shuffle(order.begin(), order.end(), std::mt19937_64(3));
  perm.resize(0);
  for (int p : order) {
    perm.add(k.scene.state.pos[p], k.scene.state.quat[p]);
    perm.id.back() = k.scene.state.id[p];
  }
  for (int mode : {0, 1, 2}) {
    auto g = gpu(mode);
    g->initialize(setup_of(k), k.scene.state);
    PlateletState a, b, c;
    g->download(a);
    g->upload(k.scene.state);  // forced rebuild, same order
    g->download(b);
    g->upload(perm);
    g->download(c);
    std::vector<int> at(c.count());
    for (int p = 0; p < c.count(); ++p) at[c.id[p]] = p;
    const bool fixed = (mode & 2) == 0;
    double worst = 0, scale = 0;
    for (int p = 0; p < a.count(); ++p) {
      const int q = at[a.id[p]];
      if (fixed) {  // integer sums: bitwise identical whatever the order
        EXPECT_EQ(a.force[p].x, c.force[q].x);
        EXPECT_EQ(a.force[p].z, c.force[q].z);
        EXPECT_EQ(a.torque[p].y, c.torque[q].y);
        EXPECT_EQ(a.force[p].y, b.force[p].y);
      }
      worst = std::max({worst, norm(a.force[p] - c.force[q]), norm(a.force[p] - b.force[p])});
      scale = std::max(scale, norm(a.force[p]));
    }
    std::cout << "[gpu resort] " << mode_name(mode) << ": max force change " << worst / scale << " (relative)\n";
    EXPECT_LT(worst, 1e-12 * scale) << mode_name(mode);
  }
}

#ifdef CLAYDEM_HAVE_CUDA
// One CUDA run of k with options o: the state at the start, after `steps` steps, and the backend's statistics.
struct CudaRun {
  PlateletState start, end;
  cuda::CudaStats stats;
};
static CudaRun run_cuda(const cuda::CudaOptions& o, const Config& k, const Dynamics& dyn, int steps) {
  CudaRun r;
  auto g = cuda::make_cuda_backend(o);
  g->initialize(setup_of(k), k.scene.state);
  g->download(r.start);
  g->advance(steps, dyn);
  g->download(r.end);
  r.stats = cuda::stats(*g);
  return r;
}
#endif

// backend.cuda.row_order: each pair's rows by descending partner count (the default) or in ascending a. Integer
// sums are order-free, so in fixed mode the forces and a 200-step trajectory are the same bit for bit; a row
// gathered with the wrong partners would change both.
TEST(GPUBackend, RowOrderChangesNoForce) {
  CLAYDEM_NEED_GPU();
#ifdef CLAYDEM_HAVE_CUDA
  const Config k = make_dense(120, 10, true);
  Dynamics dyn;
  dyn.dt = estimate_time_step(k.c, k.t, k.law).dt;
  for (const bool fixed : {true, false}) {
    PlateletState s[2], t[2];
    for (int by_count = 0; by_count < 2; ++by_count) {
      cuda::CudaOptions o;
      o.reduction = fixed ? cuda::Reduction::Fixed : cuda::Reduction::Atomic;
      o.rows_by_count = by_count == 1;
      CudaRun run = run_cuda(o, k, dyn, 200);
      s[by_count] = std::move(run.start);
      t[by_count] = std::move(run.end);
    }
    double worst = 0, scale = 0, moved = 0;
    for (int p = 0; p < s[0].count(); ++p) {
      if (fixed) {
        EXPECT_EQ(s[0].force[p].x, s[1].force[p].x);
        EXPECT_EQ(s[0].force[p].y, s[1].force[p].y);
        EXPECT_EQ(s[0].torque[p].z, s[1].torque[p].z);
        EXPECT_EQ(t[0].pos[p].x, t[1].pos[p].x);
        EXPECT_EQ(t[0].quat[p].w, t[1].quat[p].w);
      }
      worst = std::max(worst, norm(s[0].force[p] - s[1].force[p]));
      scale = std::max(scale, norm(s[0].force[p]));
      moved = std::max(moved, norm(t[0].pos[p] - s[0].pos[p]));
    }
    std::cout << "[gpu row order] " << (fixed ? "double/fixed" : "double/atomic") << ": max force change "
              << worst / scale << " (relative), largest move in 200 steps " << moved << " um\n";
    EXPECT_LT(worst, 1e-12 * scale);
    EXPECT_GT(moved, 0.0);  // the trajectory comparison compared a moving state
  }
#endif
}

// backend.cuda.prune on the rigid path: the step reads the rows re-pruned to cutoff + a fraction of the skin. A
// row keeps its partners' order and loses only partners beyond the cutoff, which add nothing, so in fixed mode
// the forces and a 1000-step trajectory (several prunes, rebuilds) are the pruneless ones bit for bit; a partner
// pruned that came within the cutoff, a stale inner list or a partner misread from a chunk would change them.
TEST(GPUBackend, PrunedRowsChangeNoTrajectory) {
  CLAYDEM_NEED_GPU();
#ifdef CLAYDEM_HAVE_CUDA
  const Config k = make_dense(120, 10, true);
  Dynamics dyn;
  dyn.dt = estimate_time_step(k.c, k.t, k.law).dt;
  for (const bool fixed : {true, false}) {
    // 0: not pruned; the partners column-major (0.25, 0.05 of the skin) and in chunks (0.25 with chunks).
    const double fractions[4] = {0, 0.25, 0.05, 0.25};
    const bool chunks[4] = {false, false, false, true};
    PlateletState s[4], t[4];
    cuda::CudaStats st[4];
    for (int v = 0; v < 4; ++v) {
      cuda::CudaOptions o;
      o.reduction = fixed ? cuda::Reduction::Fixed : cuda::Reduction::Atomic;
      o.prune = fractions[v] > 0;
      o.partner_chunks = chunks[v];
      if (o.prune) o.rigid_inner_fraction = fractions[v];
      CudaRun run = run_cuda(o, k, dyn, 1000);
      s[v] = std::move(run.start);
      t[v] = std::move(run.end);
      st[v] = run.stats;
    }
    for (int v = 1; v < 4; ++v) {
      double worst = 0, scale = 0, moved = 0, dx = 0;
      for (int p = 0; p < s[0].count(); ++p) {
        if (fixed) {
          EXPECT_EQ(s[0].force[p].x, s[v].force[p].x);
          EXPECT_EQ(s[0].torque[p].z, s[v].torque[p].z);
          EXPECT_EQ(t[0].pos[p].x, t[v].pos[p].x);
          EXPECT_EQ(t[0].pos[p].z, t[v].pos[p].z);
          EXPECT_EQ(t[0].quat[p].w, t[v].quat[p].w);
        }
        worst = std::max(worst, norm(s[0].force[p] - s[v].force[p]));
        scale = std::max(scale, norm(s[0].force[p]));
        moved = std::max(moved, norm(t[0].pos[p] - s[0].pos[p]));
        dx = std::max(dx, norm(t[0].pos[p] - t[v].pos[p]));
      }
      std::cout << "[gpu pruned rows] " << (fixed ? "double/fixed" : "double/atomic") << ", inner skin "
                << fractions[v] << " of the skin" << (chunks[v] ? ", chunks" : "") << ": " << st[v].prunes << " prunes, " << st[v].rebuilds
                << " rebuilds; the step read " << st[v].inner_entries << " of " << st[v].list_entries
                << " template pairs (" << st[v].inner_rows << " of " << st[v].rows << " rows); max force change "
                << worst / scale << " (relative), max position change after 1000 steps " << dx
                << " um, largest move " << moved << " um\n";
      EXPECT_LT(worst, 1e-12 * scale);
      EXPECT_GT(moved, 0.0);
      EXPECT_GT(st[v].prunes, 1) << "the run should re-prune";
      EXPECT_LT(st[v].inner_entries, st[v].list_entries) << "pruning should drop template pairs";
      EXPECT_EQ(st[0].inner_entries, st[0].list_entries);
      if (!fixed) EXPECT_LT(dx, 1e-9);
    }
  }
#endif
}

TEST(GPUBackend, ThousandStepTrajectoriesMatchCpu) {
  CLAYDEM_NEED_GPU();
  const Config k = make_dense(120, 10, true);
  const double dt = estimate_time_step(k.c, k.t, k.law).dt;
  Dynamics dyn;
  dyn.dt = dt;
  auto cpu = make_cpu_backend();
  cpu->initialize(setup_of(k), k.scene.state);
  cpu->advance(1000, dyn);
  PlateletState sc;
  cpu->download(sc);
  const StepReport rc = cpu->report();
  double travel = 0;
  for (int p = 0; p < sc.count(); ++p) travel = std::max(travel, norm(sc.pos[p] - k.scene.state.pos[p]));
  ASSERT_GT(rc.rebuilds, 1) << "the trajectory should need neighbour rebuilds";
  for (int mode : {0, 2, 1}) {
    auto g = gpu(mode);
    g->initialize(setup_of(k), k.scene.state);
    g->advance(1000, dyn);
    PlateletState sg;
    g->download(sg);
    const StepReport rg = g->report();
    double dx = 0, dq = 0, dv = 0, vmax = 0;
    for (int p = 0; p < sc.count(); ++p) {
      dx = std::max(dx, norm(sc.pos[p] - sg.pos[p]));
      const Quat a = sc.quat[p], b = sg.quat[p];
      dq = std::max(dq, std::sqrt((a.w - b.w) * (a.w - b.w) + (a.x - b.x) * (a.x - b.x) + (a.y - b.y) * (a.y - b.y) +
                                  (a.z - b.z) * (a.z - b.z)));
      dv = std::max(dv, norm(sc.vel[p] - sg.vel[p]));
      vmax = std::max(vmax, norm(sc.vel[p]));
    }
    const double dke = std::fabs(rg.kinetic_energy - rc.kinetic_energy) / rc.kinetic_energy;
    std::cout << "[gpu trajectory] 1000 steps dt " << dt << " us, max travel " << travel << " um, rebuilds cpu "
              << rc.rebuilds << " gpu " << rg.rebuilds << ", " << mode_name(mode) << ": max |dx| " << dx
              << " um, max |dq| " << dq << ", max |dv|/vmax " << dv / vmax << ", dKE/KE " << dke << "\n";
    // Stated tolerances: double 1e-9 um (5e-7 of the FF gap); mixed 1e-5 um.
    const bool dbl = (mode & 1) == 0;
    EXPECT_LT(dx, dbl ? 1e-9 : 1e-5) << mode_name(mode);
    EXPECT_LT(dq, dbl ? 1e-8 : 1e-4) << mode_name(mode);
    EXPECT_LT(dke, dbl ? 1e-6 : 1e-2) << mode_name(mode);
  }
}

TEST(GPUBackend, SettleCaseGivesSameOutcome) {
  CLAYDEM_NEED_GPU();
  // A small full case: 16 platelets settle under scaled gravity in a cylinder with two platens, with a strong
  // velocity scaling (drag) so that the outcome is set by packing rather than by the last bounce.
  const std::string text = R"(
[run]
name = "gpu-settle"
seed = 7
[law]
cutoff = 0.010
)" + std::string(test::kSmallCaseLaw) + R"([scene]
source = "random"
platelets = 16
min_separation = 0.02
[scene.container]
type = "cylinder"
diameter = 2.2
height = 2.5
[speed]
gravity_factor = 1e5
[[stages]]
type = "settle"
name = "settle"
max_time = 6.0
viscous_damping = 2.0
check_interval = 0.25
scale_factor = 0.95
scale_interval = 0.25

[[stages]]
type = "compress"
name = "load"
sigma_start = 2.0
sigma_end = 4.0
ratio = 2.0
max_time = 1.0
check_interval = 0.25
local_damping = 0.1
tolerance = 0.05
)";
  struct Out {
    double h, e;
    long long pairs, wall_pairs, steps;
    int active;
    std::vector<StageResult> stages;
  };
  auto run = [&](const std::string& backend, double time_factor = 0.0) {
    RunOptions o;
    o.backend = backend;
    o.quiet = true;
    o.write_outputs = false;
    Case c = read_case_string(text, "<gpu settle case>");
    if (time_factor > 0) c.time.factor = time_factor;
    Simulation sim(std::move(c), o);
    sim.run();
    PlateletState s;
    sim.backend().download(s);
    const double h = sim.sediment_height(s);
    const StepReport r = sim.backend().report();
    return Out{h, sim.void_ratio(h), r.interacting_pairs, r.wall_pairs, sim.results().at(0).steps, r.active_platelets,
               sim.results()};
  };
  const Out a = run("cpu");
  const Out b = run("cuda");
  // The outcome of this settling is chaotic: on the CPU alone, time.factor 0.2 against 0.2 (1 + 5e-10) and
  // 0.2 (1 + 1e-9) gave e 6.94, 5.88 and 5.91 after the load (claydem run, 1 thread, session 4). So the CPU is
  // also run with a step 1e-9 larger, and the GPU may differ from the CPU by 10 % plus twice that spread.
  const Out a2 = run("cpu", 0.2 * (1 + 1e-9));
  ASSERT_EQ(a2.stages.size(), a.stages.size());
  std::cout << "[gpu settle] 16 platelets, " << a.steps << " steps: cpu h " << a.h << " um, e " << a.e << ", pairs "
            << a.pairs << ", wall pairs " << a.wall_pairs << ", active " << a.active << "; gpu h " << b.h << " um, e "
            << b.e << ", pairs " << b.pairs << ", wall pairs " << b.wall_pairs << ", active " << b.active << "\n";
  // Stated tolerances: settling is chaotic, so only the outcome is compared: sediment height (hence void
  // ratio) within 10 %, sphere contacts with platelets and walls within 30 % (+ 20), same number of steps.
  std::cout << "[gpu settle] cpu with dt x (1 + 1e-9): h " << a2.h << " um, e " << a2.e << ", pairs " << a2.pairs
            << ", wall pairs " << a2.wall_pairs << "\n";
  EXPECT_EQ(b.steps, a.steps);
  EXPECT_NEAR(b.h, a.h, 0.10 * a.h + 2 * std::fabs(a2.h - a.h));
  // The contact counts take the same allowance for the chaos: one face-to-face contact more or less is some 800
  // sphere pairs (bench_gpu's stacked sample: 5.9 M for 3628 platelets, two faces each), a large share of 16
  // platelets' ~10^4 (session 13, H100: cpu 8107, gpu 12522, while e moved 7.35 -> 6.18 on the CPU alone).
  const auto spread = [](long long x, long long y) { return 2.0 * std::fabs(static_cast<double>(x - y)); };
  EXPECT_NEAR(static_cast<double>(b.pairs), static_cast<double>(a.pairs), 0.30 * a.pairs + 20 + spread(a2.pairs, a.pairs));
  EXPECT_NEAR(static_cast<double>(b.wall_pairs), static_cast<double>(a.wall_pairs),
              0.30 * a.wall_pairs + 20 + spread(a2.wall_pairs, a.wall_pairs));
  // Two load steps (2 and 4 kPa on the top platen, servo on the host): the same programme, and the void
  // ratio from the platens after each within 10 %.
  ASSERT_EQ(a.stages.size(), 3u);
  ASSERT_EQ(b.stages.size(), a.stages.size());
  for (size_t k = 1; k < a.stages.size(); ++k) {
    std::cout << "[gpu load] target " << a.stages[k].target << " kPa: cpu e " << a.stages[k].void_ratio << " sigma "
              << a.stages[k].sigma_top << " kPa (" << a.stages[k].steps << " steps); gpu e " << b.stages[k].void_ratio
              << " sigma " << b.stages[k].sigma_top << " kPa (" << b.stages[k].steps << " steps)\n";
    EXPECT_EQ(b.stages[k].target, a.stages[k].target);
    EXPECT_NEAR(b.stages[k].void_ratio, a.stages[k].void_ratio,
                0.10 * a.stages[k].void_ratio + 2 * std::fabs(a2.stages[k].void_ratio - a.stages[k].void_ratio));
  }
}

#ifdef CLAYDEM_HAVE_CUDA
// The rigid path rebuilds ahead of time from the largest relative-motion bound of each batch; when a batch still
// reaches the skin (here: platelets five times faster than in the trajectory test and a 0.001 um skin, so the
// first batch after a rebuild always does), the batch is undone and replayed step by step. The trajectory must
// still be the CPU's, whose list is checked every step.
TEST(GPUBackend, RigidPathReplaysBatchesThatOutranTheSkin) {
  CLAYDEM_NEED_GPU();
  Config k = make_dense(60, 10, true);
  for (int p = 0; p < k.scene.state.count(); ++p) {
    k.scene.state.vel[p] = 5.0 * k.scene.state.vel[p];
    k.scene.state.angmom[p] = 5.0 * k.scene.state.angmom[p];
  }
  k.c.neighbours.skin = 0.001;
  const double dt = estimate_time_step(k.c, k.t, k.law).dt;
  Dynamics dyn;
  dyn.dt = dt;
  auto cpu = make_cpu_backend();
  cpu->initialize(setup_of(k), k.scene.state);
  cpu->advance(300, dyn);
  PlateletState sc;
  cpu->download(sc);
  auto g = gpu(0);
  g->initialize(setup_of(k), k.scene.state);
  g->advance(300, dyn);
  PlateletState sg;
  g->download(sg);
  const cuda::CudaStats st = cuda::stats(*g);
  double dx = 0;
  for (int p = 0; p < sc.count(); ++p) dx = std::max(dx, norm(sc.pos[p] - sg.pos[p]));
  std::cout << "[gpu replay] " << st.path << " path, 300 steps, skin 0.001 um: batches " << st.batches << ", replayed "
            << st.replays << ", rebuilds " << st.rebuilds << ", max |dx| vs cpu " << dx << " um\n";
  ASSERT_EQ(st.path, "rigid");
  EXPECT_GT(st.replays, 0) << "the configuration must outrun the skin within a batch";
  EXPECT_LT(dx, 1e-9);
}

// Both GPU paths on the same state: the rigid path (template pairs from relative poses) and the sphere path
// (world positions, sphere list) must give the same forces to rounding, and the same pair counts.
TEST(GPUBackend, RigidAndSpherePathsAgree) {
  CLAYDEM_NEED_GPU();
  const Config k = make_dense(120, 10, false);
  cuda::CudaOptions o;
  o.rigid = true;
  auto a = cuda::make_cuda_backend(o);
  o.rigid = false;
  auto b = cuda::make_cuda_backend(o);
  a->initialize(setup_of(k), k.scene.state);
  b->initialize(setup_of(k), k.scene.state);
  PlateletState sa, sb;
  a->download(sa);
  b->download(sb);
  const Diff d = compare(sb, sa);
  const StepReport ra = a->report(), rb = b->report();
  std::cout << "[gpu paths] rigid vs sphere: force " << d.force << ", torque " << d.torque << ", pairs "
            << ra.interacting_pairs << " / " << rb.interacting_pairs << "\n";
  EXPECT_EQ(cuda::stats(*a).path, "rigid");
  EXPECT_EQ(cuda::stats(*b).path, "sphere");
  EXPECT_LT(d.force, 1e-10);
  EXPECT_LT(d.torque, 1e-10);
  EXPECT_EQ(ra.interacting_pairs, rb.interacting_pairs);
  EXPECT_EQ(ra.active_platelets, rb.active_platelets);
}

// Guards: an overlapping pair (two platelets 0.0001 um apart, below r_min) is counted, and on the rigid path in
// fixed mode the clamped force (beyond the per-pair fixed-point limit) is reported as out of range.
TEST(GPUBackend, GuardsCountClampedPairs) {
  CLAYDEM_NEED_GPU();
  Config k = make_dense(8, 4, false);  // (a periodic column of 2 would be shorter than 3 sphere reaches)
  k.scene.box = Box{};                  // two of its platelets in free space
  k.scene.state.resize(2);
  k.scene.state.pos[1] = k.scene.state.pos[0] + (k.t.thickness + 0.0001) * body_normal(k.scene.state.quat[0]);
  k.scene.state.quat[1] = k.scene.state.quat[0];
  auto cpu = make_cpu_backend();
  cpu->initialize(setup_of(k), k.scene.state);
  const StepReport rc = cpu->report();
  auto g = gpu(0);
  g->initialize(setup_of(k), k.scene.state);
  const StepReport rg = g->report();
  std::cout << "[gpu guards] clamped pairs cpu " << rc.clamped_pairs << " gpu " << rg.clamped_pairs
            << ", out of range " << rg.sum_out_of_range << ", largest contact sum " << rg.max_contact_sum << " nN\n";
  EXPECT_GT(rg.clamped_pairs, 100);
  EXPECT_GT(rg.max_contact_sum, 1e5);
  EXPECT_TRUE(rg.sum_out_of_range) << "a clamped face-to-face overlap exceeds the fixed-point range";
  EXPECT_FALSE(rg.nonfinite);
}

bool same3(const Vec3& u, const Vec3& v) { return u.x == v.x && u.y == v.y && u.z == v.z; }
// Platelets of a and b that differ in any bit of the pose, the velocities or the last step's force and torque.
int platelets_differing(const PlateletState& a, const PlateletState& b) {
  int differ = 0;
  for (int p = 0; p < a.count(); ++p)
    differ += !(same3(a.pos[p], b.pos[p]) && a.quat[p].w == b.quat[p].w && a.quat[p].x == b.quat[p].x &&
                a.quat[p].y == b.quat[p].y && a.quat[p].z == b.quat[p].z && same3(a.vel[p], b.vel[p]) &&
                same3(a.angmom[p], b.angmom[p]) && same3(a.force[p], b.force[p]) && same3(a.torque[p], b.torque[p]));
  return differ;
}

// 96 platelets in columns between two platens inside a cylinder (the top one moving down), scaled gravity, viscous
// and local damping: the walled sample of the trajectory tests below.
struct WalledSample {
  Config k;
  Dynamics dyn;
};
WalledSample walled_sample() {
  WalledSample w{make_dense(96, 12, true), Dynamics{}};
  enclose(w.k, 0.004, 0.05);  // the top platen 0.004 um above the top platelets, moving down 0.0037 um in 1000 steps
  w.dyn.dt = estimate_time_step(w.k.c, w.k.t, w.k.law).dt;
  w.dyn.gravity = {0, 0, -1e-5 * 1e5};
  w.dyn.damping.viscous = 2.0;
  w.dyn.damping.local = 0.02;
  return w;
}

// Walls, gravity, damping and a moving platen, step by step against the CPU: 96 platelets in columns between
// two platens inside a cylinder, scaled gravity, viscous and local damping, the top platen moving down. Before
// chaos amplifies rounding, the trajectories must agree as closely as the free ones do. The trajectory must stay
// physical: 108 platelets (make_dense puts one pair of them at the clamp) or a platen at 0.5 um/us (0.037 um in
// 1000 steps, crushing the 0.004 um gap and the stack's gaps) blew the CPU run up to 1e7 um/us, which the GPU's
// rigid path rightly refuses as a step larger than any skin.
TEST(GPUBackend, WallsGravityDampingTrajectoryMatchesCpu) {
  CLAYDEM_NEED_GPU();
  const WalledSample w = walled_sample();
  const Config& k = w.k;
  const Dynamics& dyn = w.dyn;
  const PlateletState& s = k.scene.state;
  auto cpu = make_cpu_backend();
  cpu->initialize(setup_of(k), s);
  for (int b = 0; b < 4; ++b) cpu->advance(250, dyn);
  PlateletState sc;
  cpu->download(sc);
  const StepReport rc = cpu->report();
  double vmax = 0;
  for (const Vec3& v : sc.vel) vmax = std::max(vmax, norm(v));
  ASSERT_EQ(rc.clamped_pairs, 0) << "the CPU trajectory reached the clamp: the test configuration is not physical";
  ASSERT_LT(vmax, 2.0) << "um/us: the CPU trajectory blew up (initial speeds <= 0.14 um/us)";
  ASSERT_GT(rc.wall_pairs, 1000);
  for (int mode : {0, 2}) {
    auto g = gpu(mode);
    g->initialize(setup_of(k), s);
    for (int b = 0; b < 4; ++b) g->advance(250, dyn);
    PlateletState sg;
    g->download(sg);
    const StepReport rg = g->report();
    double dx = 0;
    for (int p = 0; p < sc.count(); ++p) dx = std::max(dx, norm(sc.pos[p] - sg.pos[p]));
    const double top_gpu = g->walls()[1].point.z, top_cpu = cpu->walls()[1].point.z;
    std::cout << "[gpu walls trajectory] 1000 steps, " << mode_name(mode) << ": max |dx| " << dx << " um, top platen "
              << top_cpu << " / " << top_gpu << " um, wall normal loads cpu " << rc.wall_normal_mean[0] << " "
              << rc.wall_normal_mean[1] << " " << rc.wall_normal_mean[2] << " gpu " << rg.wall_normal_mean[0] << " "
              << rg.wall_normal_mean[1] << " " << rg.wall_normal_mean[2] << ", wall pairs " << rc.wall_pairs << " / "
              << rg.wall_pairs << "\n";
    EXPECT_LT(dx, 1e-9) << mode_name(mode);
    EXPECT_NEAR(top_gpu, top_cpu, 1e-12);
    EXPECT_EQ(rg.wall_pairs, rc.wall_pairs);
    for (int w = 0; w < 3; ++w)
      EXPECT_NEAR(rg.wall_normal_mean[w], rc.wall_normal_mean[w], 1e-8 * std::fabs(rc.wall_normal_mean[w]) + 1e-9) << w;
  }
}
// The fused step (up to four kernels a step: poses, rows with the wall items, scatter, finish with the next step's kick
// + drift; by default no scatter kernel, its values gathered by the finish) runs the split step's parts on the same
// values: in fixed mode the trajectory must be the split one bit
// for bit, through walls, gravity, damping, a moving platen, rebuilds and batches of every length (1 to 32 steps,
// graphs composed by binary digits). The fused step runs with overlap (its kernels programmatic dependents of the
// one before, the default), with overlap but the rows and scatter launched plain (as for a dense list of many
// waves), and without: a kernel that read its predecessor's output before waiting for it would differ here.
TEST(GPUBackend, FusedStepIsTheSplitStep) {
  CLAYDEM_NEED_GPU();
  const WalledSample w = walled_sample();
  const Config& k = w.k;
  const Dynamics& dyn = w.dyn;
  // The fused runs put the wall items in the rows kernel (the default) but for kWallsWithPoses, which has them in
  // the pose kernel; the poses come from a pose kernel but in the last three, which form them in the rows kernel
  // (backend.cuda.poses = "rows", with and without overlap, and "auto").
  // kPosesAuto: the default, which picks the rows form for this sample (its rows grid is under a wave).
  // The fused runs gather the pair sums in the finish kernel (backend.cuda.scatter = "finish", the default; its
  // batches of even length), but for kScatterKernel and kPoseKernelScatterKernel, which keep the scatter kernel:
  // the split step always has it, so the gathered integers must be the scatter's.
  constexpr int kSplit = 0, kOverlap = 1, kNoOverlap = 2, kRowsPlain = 3, kWallsWithPoses = 4, kPosesInRows = 5,
                kPosesInRowsNoOverlap = 6, kPosesAuto = 7, kScatterKernel = 8, kPoseKernelScatterKernel = 9,
                kRuns = 10;
  const char* names[kRuns] = {"split", "fused, overlap", "fused, no overlap", "fused, overlap but not at the rows",
                              "fused, overlap, walls with the poses", "fused, overlap, poses in the rows",
                              "fused, no overlap, poses in the rows", "fused, overlap, poses auto",
                              "fused, overlap, poses auto, scatter kernel", "fused, overlap, scatter kernel"};
  PlateletState out[kRuns];
  std::vector<Wall> walls[kRuns];
  StepReport rep[kRuns];
  long long graphs[kRuns] = {};
  for (int v = 0; v < kRuns; ++v) {
    cuda::CudaOptions o;
    o.rigid = true;
    o.fused_step = v != kSplit;
    o.overlap = v != kNoOverlap && v != kPosesInRowsNoOverlap;
    if (v == kRowsPlain) o.overlap_rows_waves = 0;
    o.walls_in_rows = v != kWallsWithPoses;
    const bool poses_in_rows = v == kPosesInRows || v == kPosesInRowsNoOverlap;
    o.poses = v == kPosesAuto || v == kScatterKernel ? cuda::CudaOptions::PosePlace::Auto
              : poses_in_rows ? cuda::CudaOptions::PosePlace::Rows : cuda::CudaOptions::PosePlace::Kernel;
    o.scatter_in_finish = v != kScatterKernel && v != kPoseKernelScatterKernel;
    auto g = cuda::make_cuda_backend(o);
    g->initialize(setup_of(k), k.scene.state);
    // An energy evaluation midway (its own pose, rows and scatter kernels): without a pose kernel in the step, the
    // pair accumulators it leaves must be clear, or the next step's sums would differ.
    for (int n : {1, 7, 20, 32, 33, 250, 157, 500}) {
      g->advance(n, dyn);
      if (n == 33) EXPECT_TRUE(std::isfinite(g->potential_energy()));
    }
    g->download(out[v]);
    walls[v] = g->walls();
    rep[v] = g->report();
    const cuda::CudaStats st = cuda::stats(*g);
    graphs[v] = st.batches;
    EXPECT_EQ(g->name().find("split step") != std::string::npos, v == kSplit) << g->name();
    EXPECT_EQ(g->name().find("no overlap") != std::string::npos, v == kNoOverlap || v == kPosesInRowsNoOverlap)
        << g->name();
    EXPECT_EQ(g->name().find("walls with poses") != std::string::npos, v == kWallsWithPoses) << g->name();
    EXPECT_EQ(g->name().find("poses in rows") != std::string::npos, poses_in_rows) << g->name();
    EXPECT_EQ(g->name().find("scatter kernel") != std::string::npos, v == kScatterKernel || v == kPoseKernelScatterKernel)
        << g->name();
    // Which form ran.
    EXPECT_GE(st.batched_steps, 1000);
    EXPECT_EQ(st.steps_poses_in_rows, poses_in_rows || v == kPosesAuto || v == kScatterKernel ? st.batched_steps : 0)
        << names[v];
  }
  // Bitwise: every component of the pose, the velocities and the last step's force and torque.
  for (int v = 1; v < kRuns; ++v) {
    ASSERT_EQ(out[kSplit].count(), out[v].count());
    const int differ = platelets_differing(out[kSplit], out[v]);
    std::cout << "[gpu fused step] 1000 steps in 8 advances: platelets differing split vs " << names[v] << " "
              << differ << ", batches " << graphs[kSplit] << " / " << graphs[v] << ", wall pairs "
              << rep[kSplit].wall_pairs << " / " << rep[v].wall_pairs << ", top platen " << walls[kSplit][1].point.z
              << " / " << walls[v][1].point.z << "\n";
    EXPECT_EQ(differ, 0) << names[v];
    EXPECT_EQ(rep[kSplit].wall_pairs, rep[v].wall_pairs) << names[v];
    EXPECT_EQ(rep[kSplit].interacting_pairs, rep[v].interacting_pairs) << names[v];
    EXPECT_EQ(walls[kSplit][1].point.z, walls[v][1].point.z) << names[v];
    for (int w = 0; w < 3; ++w) EXPECT_EQ(rep[kSplit].wall_normal_mean[w], rep[v].wall_normal_mean[w]) << names[v] << w;
  }
  EXPECT_GT(rep[kSplit].wall_pairs, 1000);
}

// backend.cuda.pair_skin: the platelet-pair list and the wall items at a multiple of the rows' skin. The pair list
// lasts while the centres move less than half the pair skin, the rows while each pair's relative motion is within
// the rows' skin. Dense stacks drifting together at 3 um/us (their own velocities 0.1 um/us): at factor 1 the
// centres force a rebuild every few batches, at 4 the pair list outlasts them. In fixed mode the trajectory must
// be factor 1's bit for bit, periodic and walled (platens, cylinder, a moving top): a pair or wall item missed by the
// wider list's bounds, or a row list kept too long, would change it.
TEST(GPUBackend, PairSkinChangesNoTrajectory) {
  CLAYDEM_NEED_GPU();
#ifdef CLAYDEM_HAVE_CUDA
  Config drifting = make_dense(120, 10, true);
  for (Vec3& v : drifting.scene.state.vel) v += Vec3{1.8, -1.2, 2.1};  // |drift| 3.0 um/us
  Dynamics dyn;
  dyn.dt = estimate_time_step(drifting.c, drifting.t, drifting.law).dt;
  const WalledSample w = walled_sample();
  const double factors[3] = {1, 2, 4};
  for (int sample = 0; sample < 2; ++sample) {
    const Config& k = sample == 0 ? drifting : w.k;
    const Dynamics& d = sample == 0 ? dyn : w.dyn;
    PlateletState out[3];
    std::vector<Wall> walls[3];
    StepReport rep[3];
    cuda::CudaStats st[3];
    for (int v = 0; v < 3; ++v) {
      cuda::CudaOptions o;
      o.adaptive_skin = false;  // the case's skin throughout: the rebuild counts are then the bounds' alone
      o.pair_skin_factor = factors[v];
      auto g = cuda::make_cuda_backend(o);
      g->initialize(setup_of(k), k.scene.state);
      for (int n : {250, 250, 500}) g->advance(n, d);
      g->download(out[v]);
      walls[v] = g->walls();
      rep[v] = g->report();
      st[v] = cuda::stats(*g);
    }
    for (int v = 1; v < 3; ++v) {
      const int differ = platelets_differing(out[0], out[v]);
      std::cout << "[gpu pair skin] " << (sample == 0 ? "drifting periodic stacks" : "walled sample")
                << ", 1000 steps, pair skin x" << factors[v] << " against x1: platelets differing " << differ
                << ", rebuilds " << st[0].rebuilds << " / " << st[v].rebuilds << ", platelet pairs "
                << st[0].platelet_pairs << " / " << st[v].platelet_pairs << ", wall pairs " << rep[0].wall_pairs
                << " / " << rep[v].wall_pairs << "\n";
      EXPECT_EQ(differ, 0) << factors[v];
      EXPECT_EQ(rep[0].interacting_pairs, rep[v].interacting_pairs) << factors[v];
      EXPECT_EQ(rep[0].wall_pairs, rep[v].wall_pairs) << factors[v];
      if (sample == 1) EXPECT_EQ(walls[0][1].point.z, walls[v][1].point.z) << "the top platen";  // (periodic: none)
      EXPECT_GE(st[v].platelet_pairs, st[0].platelet_pairs) << "a wider pair list holds at least the same pairs";
    }
    if (sample == 0) {
      EXPECT_GT(st[0].rebuilds, 8) << "the drift should force rebuilds at factor 1";
      EXPECT_LT(2 * st[2].rebuilds, st[0].rebuilds) << "at factor 4 the pair list should outlast the common drift";
    } else {
      EXPECT_GT(rep[0].wall_pairs, 1000);
    }
  }
#endif
}

#ifdef CLAYDEM_HAVE_CUDA
// The two samples the list options' trajectory tests run on: dense periodic stacks drifting together at 3 um/us (a
// rebuild every few batches) and the walled sample (platens, cylinder, a moving top platen, wall items).
struct ListSample {
  Config k;
  Dynamics dyn;
  const char* name = "";
};
std::vector<ListSample> list_samples() {
  std::vector<ListSample> s(2);
  s[0].k = make_dense(120, 10, true);
  for (Vec3& v : s[0].k.scene.state.vel) v += Vec3{1.8, -1.2, 2.1};
  s[0].dyn.dt = estimate_time_step(s[0].k.c, s[0].k.t, s[0].k.law).dt;
  s[0].name = "drifting periodic stacks";
  const WalledSample w = walled_sample();
  s[1].k = w.k;
  s[1].dyn = w.dyn;
  s[1].name = "walled sample";
  return s;
}
// One run of a sample with options o: the advances, then the state, report, walls, stats and backend name.
struct ListRun {
  PlateletState out;
  StepReport rep;
  std::vector<Wall> walls;
  cuda::CudaStats st;
  std::string name;
};
ListRun run_list_sample(const ListSample& s, const cuda::CudaOptions& o, std::initializer_list<int> advances) {
  ListRun r;
  auto g = cuda::make_cuda_backend(o);
  g->initialize(setup_of(s.k), s.k.scene.state);
  for (int n : advances) g->advance(n, s.dyn);
  g->download(r.out);
  r.rep = g->report();
  r.walls = g->walls();
  r.st = cuda::stats(*g);
  r.name = g->name();
  return r;
}
// Two runs of one sample that must follow the same trajectory (fixed mode): every platelet bit for bit, the same
// interacting and wall pairs and top platen, and (same_rebuilds) the same rebuilds. The adaptive skin follows
// measured host time (adapt_rigid_skin), so two runs with it may rebuild at other steps and still follow one
// trajectory: the forces do not depend on the list. Returns the platelets that differ.
int expect_same_trajectory(const ListRun& a, const ListRun& b, bool same_rebuilds = true) {
  const int differ = platelets_differing(a.out, b.out);
  EXPECT_EQ(differ, 0);
  if (same_rebuilds) EXPECT_EQ(a.st.rebuilds, b.st.rebuilds);
  EXPECT_EQ(a.rep.interacting_pairs, b.rep.interacting_pairs);
  EXPECT_EQ(a.rep.wall_pairs, b.rep.wall_pairs);
  if (a.walls.size() > 1 && b.walls.size() > 1) EXPECT_EQ(a.walls[1].point.z, b.walls[1].point.z) << "the top platen";
  return differ;
}
// Each list sample twice, the skin fixed and then adaptive, each time run with the two option sets v = 0, 1 that
// set_option makes; check(sample, index, adaptive, runs) asserts on the pair. With the skin fixed the two runs must
// also rebuild at the same steps; the adaptive skin follows measured host time, so there only the trajectory.
template <class SetOption, class Check>
void for_each_list_pair(std::initializer_list<int> advances, SetOption set_option, Check check) {
  const std::vector<ListSample> samples = list_samples();
  for (size_t sample = 0; sample < samples.size(); ++sample)
    for (const bool adaptive : {false, true}) {
      ListRun run[2];
      for (int v = 0; v < 2; ++v) {
        cuda::CudaOptions o;
        o.adaptive_skin = adaptive;
        set_option(o, v);
        run[v] = run_list_sample(samples[sample], o, advances);
      }
      check(samples[sample], sample, adaptive, run);
    }
}

#endif

// backend.cuda.narrow: the fill places the rows the count pass stashed ("stash", the default) or searches again
// ("search"). Each row must land where the search writes it with the same partners, so in fixed mode the trajectory
// is the same bit for bit, periodic (drifting stacks: a rebuild every few batches) and walled. After the first rebuild
// (nothing stashed yet) the stash must serve the rebuilds but those whose rows outgrew it (in number or in width:
// the stash is as wide as the longest row seen, with room). With the skin fixed the rebuilds and their rows must be
// the same too; with the adaptive skin (which follows measured host time, so the rebuilds may differ) the trajectory.
TEST(GPUBackend, NarrowStashIsTheSearch) {
  CLAYDEM_NEED_GPU();
#ifdef CLAYDEM_HAVE_CUDA
  for_each_list_pair(
      {250, 250, 500}, [](cuda::CudaOptions& o, int v) { o.narrow_stash = v == 0; },
      [](const ListSample& s, size_t sample, bool adaptive, const ListRun (&run)[2]) {
        for (int v = 0; v < 2; ++v)
          EXPECT_EQ(run[v].name.find("narrow search") != std::string::npos, v == 1) << run[v].name;
        const cuda::CudaStats st[2] = {run[0].st, run[1].st};
        const int differ = expect_same_trajectory(run[0], run[1], !adaptive);
        std::cout << "[gpu narrow stash] " << s.name << (adaptive ? ", adaptive" : ", fixed")
                  << " skin, 1000 steps: platelets differing " << differ << ", rebuilds " << st[0].rebuilds << " / "
                  << st[1].rebuilds << ", stash placed " << st[0].narrow_placed << " searched "
                  << st[0].narrow_searched << ", rows " << st[0].rows << " / " << st[1].rows << "\n";
        if (!adaptive) EXPECT_EQ(st[0].rows, st[1].rows);
        EXPECT_EQ(st[1].narrow_placed, 0) << "search: every fill searches";
        EXPECT_EQ(st[0].narrow_placed + st[0].narrow_searched, st[0].rebuilds);
        EXPECT_GE(st[0].narrow_searched, 1) << "the first rebuild has nothing stashed";
        EXPECT_GT(st[0].narrow_placed, st[0].narrow_searched) << "the stash should serve most rebuilds";
        if (sample == 0) EXPECT_GT(st[0].rebuilds, 8) << "the drift should force rebuilds";
      });
#endif
}

// The step graphs outlive rebuilds (CudaOptions::graphs_across_rebuilds): the kernels read the live list counts and
// skins from the device, and the launches are sized by slots that grow rarely, so a rebuild whose lists fit needs no
// new capture. A graph kept with a stale pointer, size or skin would change the trajectory: in fixed mode it must be
// the one of graphs captured again at every rebuild, bit for bit, for the drifting periodic stacks (a rebuild every
// few batches) and the walled sample (a moving platen, wall items). Twice: with the skin fixed, where the rebuilds
// must be the same ones too, and with the adaptive skin, whose changes the kept graphs must read from the device
// (the rebuilds may then differ: the skin follows measured host time, which the captures change; session 26's
// first GPU run had 8 against 6 in the walled sample, with the same trajectory).
TEST(GPUBackend, StepGraphsOutliveRebuilds) {
  CLAYDEM_NEED_GPU();
#ifdef CLAYDEM_HAVE_CUDA
  for_each_list_pair(
      {250, 20, 7, 250, 33, 440}, [](cuda::CudaOptions& o, int v) { o.graphs_across_rebuilds = v == 0; },
      [](const ListSample& s, size_t sample, bool adaptive, const ListRun (&run)[2]) {
        const cuda::CudaStats st[2] = {run[0].st, run[1].st};
        const int differ = expect_same_trajectory(run[0], run[1], !adaptive);
        std::cout << "[gpu graphs across rebuilds] " << s.name << (adaptive ? ", adaptive" : ", fixed")
                  << " skin, 1000 steps: platelets differing " << differ << ", rebuilds " << st[0].rebuilds << " / "
                  << st[1].rebuilds << ", skin changes " << st[0].skin_changes << " / " << st[1].skin_changes
                  << ", captures " << st[0].captures << " / " << st[1].captures
                  << ", rebuilds that changed the graphs " << st[0].graph_key_changes << "\n";
        EXPECT_GT(st[1].graph_key_changes, st[0].graph_key_changes) << "false: captured again at every rebuild";
        EXPECT_LT(st[0].graph_key_changes, st[0].rebuilds) << "some rebuild should have fit the slots";
        EXPECT_LT(st[0].captures, st[1].captures);
        if (sample == 0) {
          EXPECT_GT(st[0].rebuilds, 8) << "the drift should force rebuilds";
          if (adaptive) EXPECT_GT(st[0].skin_changes, 0) << "the kept graphs should have met a skin change";
        }
      });
#endif
}

// An advance's last batch packs the host mirror with its status read (advance_rigid): the report and the state read
// from it are those of a mirror packed afterwards with a round trip of its own, to the bit, also when a look-ahead
// rebuild or prune ran after that batch (in this sample most advances end with one).
TEST(GPUBackend, TheBatchMirrorIsAFreshMirror) {
  CLAYDEM_NEED_GPU();
  const WalledSample w = walled_sample();
  const Config& k = w.k;
  const Dynamics& dyn = w.dyn;
  cuda::CudaOptions o;
  o.rigid = true;
  auto g = cuda::make_cuda_backend(o);
  g->initialize(setup_of(k), k.scene.state);
  int compared = 0, with_list_change = 0;
  for (int n : {20, 20, 7, 33, 20, 64, 20}) {
    const long long with_batch = cuda::stats(*g).mirror_with_batch;
    const long long lists = cuda::stats(*g).rebuilds + cuda::stats(*g).prunes;
    g->advance(n, dyn);
    const bool from_batch = cuda::stats(*g).mirror_with_batch == with_batch + 1;
    with_list_change += from_batch && cuda::stats(*g).rebuilds + cuda::stats(*g).prunes > lists;
    const long long trips = cuda::stats(*g).mirror_round_trips;
    const StepReport a = g->report();
    PlateletState sa;
    g->download(sa);
    // A fresh mirror was packed only if the batch's was not kept (a replay).
    EXPECT_EQ(cuda::stats(*g).mirror_round_trips, trips + (from_batch ? 0 : 1)) << n;
    g->scale_velocities(1.0);  // x 1.0 changes no bit, and marks the mirror stale
    const StepReport b = g->report();
    PlateletState sb;
    g->download(sb);
    ASSERT_EQ(sa.count(), sb.count());
    EXPECT_EQ(platelets_differing(sa, sb), 0) << n;
    EXPECT_EQ(a.kinetic_energy, b.kinetic_energy) << n;
    EXPECT_EQ(a.max_speed, b.max_speed) << n;
    EXPECT_EQ(a.sum_net_force, b.sum_net_force) << n;
    EXPECT_EQ(a.sum_contact_force, b.sum_contact_force) << n;
    EXPECT_EQ(a.interacting_pairs, b.interacting_pairs) << n;
    EXPECT_EQ(a.wall_pairs, b.wall_pairs) << n;
    EXPECT_EQ(a.clamped_pairs, b.clamped_pairs) << n;
    EXPECT_EQ(a.steps_done, b.steps_done) << n;
    ASSERT_EQ(a.wall_force.size(), b.wall_force.size());
    for (size_t w = 0; w < a.wall_force.size(); ++w) {
      EXPECT_TRUE(same3(a.wall_force[w], b.wall_force[w])) << n << " wall " << w;
      EXPECT_TRUE(same3(a.wall_force_mean[w], b.wall_force_mean[w])) << n << " wall " << w;
      EXPECT_EQ(a.wall_normal_mean[w], b.wall_normal_mean[w]) << n << " wall " << w;
    }
    compared += from_batch;
  }
  std::cout << "[gpu batch mirror] advances whose report came from their last batch: " << compared
            << " of 7, of them with a rebuild or prune in the advance " << with_list_change << "\n";
  EXPECT_GE(compared, 6);
  EXPECT_GE(with_list_change, 3);
  EXPECT_GT(g->report().wall_pairs, 0);
}

// The servo's platen stiffness formed on the device with each advance's mirror (Backend::wall_stiffness) is the sum
// wall_tangent_stiffness forms from a download of the same state, to rounding (its sum runs in another order), for
// the moving top platen and the cylinder, on both paths, with no round trip of its own after an advance; a wall not
// named gets NaN (the servo then downloads), and so does every wall once the name is withdrawn.
TEST(GPUBackend, PlatenStiffnessIsTheHostSum) {
  CLAYDEM_NEED_GPU();
  const WalledSample w = walled_sample();
  const Config& k = w.k;
  for (const bool rigid : {true, false}) {
    cuda::CudaOptions o;
    o.rigid = rigid;
    auto g = cuda::make_cuda_backend(o);
    g->initialize(setup_of(k), k.scene.state);
    EXPECT_TRUE(std::isnan(g->wall_stiffness(1))) << "no wall named yet";
    g->advance(1000, w.dyn);  // the top platen 0.0037 um lower: in reach of the top platelets
    int compared = 0, from_batch = 0;
    for (int wall : {1, 2}) {
      g->stiffness_wall(wall);
      for (int n : {20, 33, 20}) {
        const long long with_batch = cuda::stats(*g).mirror_with_batch;
        g->advance(n, w.dyn);
        const long long trips = cuda::stats(*g).mirror_round_trips;
        const double k_dev = g->wall_stiffness(wall);
        if (cuda::stats(*g).mirror_with_batch == with_batch + 1) {  // (not after a replay)
          EXPECT_EQ(cuda::stats(*g).mirror_round_trips, trips) << "the advance's own mirror carries it";
          ++from_batch;
        }
        EXPECT_TRUE(std::isnan(g->wall_stiffness(3 - wall))) << "only the named wall";
        PlateletState s;
        g->download(s);
        const double k_host = wall_tangent_stiffness(k.t, k.law, s, g->walls()[wall]);
        // The top platen presses the top platelets (repulsion: stiffening); the cylinder may hold its spheres in the
        // attraction, whose stiffness the sum leaves out.
        if (wall == 1) ASSERT_GT(k_host, 0) << "the platen must press platelets for the comparison to mean anything";
        if (n == 20 && compared % 3 == 0)
          std::cout << "[gpu platen stiffness] " << (rigid ? "rigid" : "sphere") << " wall " << wall << ": device " << k_dev
                    << " nN/um, host " << k_host << "\n";
        EXPECT_NEAR(k_dev, k_host, 1e-12 * k_host) << (rigid ? "rigid" : "sphere") << " wall " << wall << " n " << n;
        EXPECT_EQ(g->wall_stiffness(wall), k_dev) << "the same value when read again";
        ++compared;
      }
    }
    g->stiffness_wall(-1);
    g->advance(20, w.dyn);
    EXPECT_TRUE(std::isnan(g->wall_stiffness(1))) << "withdrawn";
    EXPECT_EQ(compared, 6);
    if (rigid) EXPECT_GE(from_batch, 4) << "most advances' mirrors come from their last batch";
  }
}
#endif
