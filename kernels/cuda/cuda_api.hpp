// Host-side entry points of the CUDA backend beyond the common Backend interface: the precision and
// reduction modes, statistics for the benchmark, and a copy-bandwidth probe. Plain C++ (no CUDA header), so
// tests and benchmarks compiled by g++ can include it; it is only linked when CLAYDEM_HAVE_CUDA is defined.
#pragma once
#include <cstddef>
#include <memory>
#include <string>

#include "claydem/backend.hpp"

namespace claydem::cuda {

enum class Precision { Double, Mixed };  // Mixed: relative vector in double, distance and law in float
enum class Reduction { Fixed, Atomic };  // Fixed: 64-bit fixed-point integer atomics (bitwise reproducible)

struct CudaOptions {
  Precision precision = Precision::Double;
  Reduction reduction = Reduction::Fixed;
  // Both paths read a pruned (two-level) list (backend.cuda.prune; CLAYDEM_GPU_PRUNE=0 turns it off). Sphere path:
  // the force kernel's inner list. Rigid path: the rows and partners within cutoff + rigid_inner_fraction x skin,
  // re-pruned from the rebuild's rows when a pair's motion since the last prune nears that inner skin (the same
  // sums in the same order: in fixed mode the trajectory is bitwise the one without pruning).
  bool prune = true;
  double rigid_inner_fraction = 0.25;  // CLAYDEM_GPU_INNER_SKIN (0 < f <= 1), for bench_gpu's sweeps
  // Rigid path, pruned rows: their partners column-major as the full rows (backend.cuda.partners = "columns", the
  // default), or eight 16-bit indices to a 16-byte chunk ("chunks": one load a row, not one a partner). Chunks
  // passed the GPU tests in session 19 (H100) and were 1.4 % faster dense and 2.7 % slower on a reduced loading
  // (bench/NOTES.md v17), so they stay an option.
  bool partner_chunks = false;
  // Rigid path (the default; CLAYDEM_GPU_PATH=sphere for the other): platelet-pair lists of template sphere pairs
  // evaluated from relative poses, batches of steps as one CUDA graph with the host synchronised once a batch.
  // Default since session 11, when every GPU test passed on an H100 and it was faster than the sphere path dense
  // (0.285 against 0.364 ms/step) and dilute (0.031 against 0.140; bench/NOTES.md). The sphere path (per-sphere
  // world positions, Morton-sorted sphere list) runs mixed precision.
  bool rigid = true;
  // Rigid path: the rows kernel prefetches the next partner's record (backend.cuda.rows = "prefetch"|"plain"); same
  // sums in the same order, a different latency/occupancy trade. Plain until a GPU run has compared them.
  bool rows_prefetch = false;
  // Rigid path: one thread per template pair instead of per row (backend.cuda.rows = "entries"): no lane idles
  // while the longest row of its warp finishes; a's record loaded per pair. Fixed mode rounds per pair instead
  // of per row (still bitwise reproducible, ~1e-12 from the row kernels). Overrides rows_prefetch.
  bool rows_entries = false;
  // Rigid path: the skin follows the measured cost per step (backend.cuda.skin = "adapt"|"cost"|"case"; case: the
  // case's neighbours.skin throughout). Forces and trajectory do not depend on it. "cost" is session 20's rule, the
  // cost comparison alone; "adapt" also grows the skin after a list whose rebuild took over a quarter of its time.
  bool adaptive_skin = true;
  bool skin_grows_on_rebuild_share = true;
  // The adapted skin's upper limit as a multiple of the case's (backend.cuda.skin_limit = "8" | "16" | "32").
  double skin_limit_factor = 8;
  // Rigid path: the platelet-pair list's (and the wall items') skin as a multiple of the rows' skin
  // (backend.cuda.pair_skin = "1" | "2" | "4" | "8", CLAYDEM_GPU_PAIR_SKIN). The rows stay valid while each pair's
  // relative motion is within the rows' skin; the pair list while every platelet's centre has moved less than half
  // the pair skin. Platelets moving together move far and barely relative to each other: at factor 1 the centre
  // bound would force their rebuilds (the GPU test's drifting stacks). A wider pair list adds
  // pairs without rows (a pose and a bound a step each). The forces do not depend on it (fixed mode: bitwise).
  // Measured (H200, session 24, bench/NOTES.md v21): in reduced B's settle the centres alone forced 161 of 13 581
  // look-ahead rebuilds, so factor 4 changed nothing there (23 374 against 23 423 steps a second), and it listed
  // 5.5 % more pairs in the dilute bench (0.0349 against 0.0341 ms a step). So 1 stays the default.
  double pair_skin_factor = 1;
  // Rigid path: the narrow phase's fill (backend.cuda.narrow = "stash" | "search", CLAYDEM_GPU_NARROW). The count
  // pass finds every row; "stash" keeps them in a scratch list sized by the last rebuild's rows, and the fill only
  // puts them in place (a rebuild whose rows outgrow it searches again, and the list grows); "search" repeats the
  // count's search to write them (session 24's two passes). The same rows in the same places: bitwise the same
  // trajectory in fixed mode.
  bool narrow_stash = true;
  // Rigid path, pruned rows: the captured step graphs outlive a rebuild whose lists fit the slots the launches are
  // sized by (the kernels read the live counts and skins from the device). false: every rebuild captures them again
  // (session 24's behaviour; for the GPU test that compares the two).
  bool graphs_across_rebuilds = true;
  // Rigid path: a step as two to four kernels (backend.cuda.step = "fused": poses, rows with the wall items, scatter,
  // and the finish with the next step's kick + drift; poses_in_rows and scatter_in_finish below take the first and
  // the third into their neighbours) or six (split: one per part). The same parts on the same values:
  // bitwise the same trajectory in fixed mode.
  bool fused_step = true;
  // Rigid path: within each platelet pair, its rows by descending partner count (backend.cuda.row_order =
  // "count"), or in ascending a as the narrow phase writes them ("a"). A warp runs as long as its longest row, so
  // rows of like counts side by side idle fewer lanes; integer sums are order-free, so in fixed mode the forces are
  // the same bit for bit either way.
  bool rows_by_count = true;
  // Rigid path, fused step: each kernel after the first is launched while the one before still runs (programmatic
  // dependent launch, sm_90+; backend.cuda.overlap, CLAYDEM_GPU_OVERLAP=0 turns it off) and waits on the device for
  // it before reading what it wrote (grid_dependency.cuh): the launch gaps leave the step's critical path. The same
  // kernels on the same values: bitwise the same trajectory in fixed mode.
  bool overlap = true;
  // ... except at the two ends of a rows kernel of more than this many waves of resident blocks (dense: 18): there
  // overlap measured 3 % slower on an H100 (bench/NOTES.md v17), where the gaps are a small share of the step. Four,
  // not one (session 19's value): a reduced sample's rows grid, 0.8 of a wave at the case's skin, passes one wave
  // as the adaptive skin grows: the rule then dropped overlap at those times, and each crossing changes the step
  // graphs' edges (programmatic or not), which an exec update cannot do, the likely cause of 114-208 failed updates
  // in 16 s of D's loading in session 20 (H200) against 0 for binaries without the rule (bench/NOTES.md v18); at
  // four waves D's loading had 0 in session 21 (H200 and H100, v19).
  // CLAYDEM_GPU_OVERLAP_WAVES, for bench_gpu's comparisons.
  double overlap_rows_waves = 4.0;
  // Rigid path, fused step: the wall items as blocks of the rows kernel after its rows (backend.cuda.walls =
  // "rows", CLAYDEM_GPU_WALLS=rows|pose), beside the rows instead of before them in the pose kernel ("pose"). The
  // same sums: bitwise the same trajectory in fixed mode; 0.3-0.9 % less GPU time a batch of a reduced loading
  // (H200, two calls, bench/NOTES.md v18).
  bool walls_in_rows = true;
  // Rigid path, fused step with the walls in the rows kernel: where the pairs' relative poses are formed
  // (backend.cuda.poses, CLAYDEM_GPU_POSES=auto|rows|kernel). Kernel: a pose kernel before the rows. Rows: no pose
  // kernel; each row forms its pair's pose and the pairs' motion bounds are blocks of the rows kernel, three kernels a
  // step. The same sums: bitwise the same trajectory in fixed mode. Auto (the default): rows while the rows grid is
  // at most poses_rows_waves waves, decided at each rebuild (which zeroes the pair sums, so a change is safe). H200,
  // session 21 (bench/NOTES.md v19): reduced D's loading 6.4 % less GPU time a batch with rows (0.8 of a wave); the
  // dense bench (18 waves) 11 % slower with rows, where a pose per row costs more than the pose kernel.
  // Rigid path, fused step: where the pair sums become the platelets' forces (backend.cuda.scatter,
  // CLAYDEM_GPU_SCATTER=finish|kernel). Kernel: a scatter kernel, one thread a pair adding both platelets' values with
  // atomics. Finish: no scatter kernel; each block of the finish kernel gathers the pairs' values of its
  // platelets (PlatePairsView, rigid_kernels.hpp), the pair sums in two alternating buffers; batches of an odd number of steps
  // (a 1-step graph, the replay's single steps) use the scatter kernel. The same integers: bitwise the same
  // trajectory in fixed mode.
  bool scatter_in_finish = true;
  enum class PosePlace { Auto, Kernel, Rows };
  PosePlace poses = PosePlace::Auto;
  double poses_rows_waves = 4.0;
  bool general_law = false;  // backend.law = "general": law_force for any exponents even for 6/5
  int device = 0;
};

// The case's [backend] keys (backend.cuda.precision, .reduction, .path, .prune, .rows, .skin, .pair_skin, .step, .row_order,
// .partners, .overlap, .walls, .poses, .scatter, backend.law;
// defaults for absent keys) as CudaOptions (kernels/cuda/cuda_options.cpp). Throws std::invalid_argument naming
// the key.
CudaOptions options_from(const BackendOptions& options);

// For bench/bench_gpu only (claydem run reads these once as case overrides, host/case.cpp): reads
// CLAYDEM_GPU_PRECISION (double|mixed), CLAYDEM_GPU_REDUCTION (fixed|atomic), CLAYDEM_GPU_PRUNE (1|0),
// CLAYDEM_GPU_PATH (rigid|sphere), CLAYDEM_GPU_ROWS (prefetch|plain|entries), CLAYDEM_GPU_SKIN (adapt|cost|case), CLAYDEM_GPU_PAIR_SKIN (1|2|4|8) and
// CLAYDEM_GPU_STEP (fused|split), CLAYDEM_GPU_ROW_ORDER (count|a), CLAYDEM_GPU_PARTNERS (columns|chunks),
// CLAYDEM_GPU_OVERLAP (1|0), CLAYDEM_GPU_WALLS (rows|pose), CLAYDEM_GPU_POSES (auto|kernel|rows), CLAYDEM_GPU_SCATTER (finish|kernel), CLAYDEM_GPU_INNER_SKIN (the rigid path's inner
// skin as a fraction of the skin, bench_gpu only);
// defaults otherwise.
CudaOptions options_from_environment();
std::string to_string(Precision p);
std::string to_string(Reduction r);

struct CudaStats {
  long long steps = 0;             // steps timed since reset
  long long rebuilds = 0;          // neighbour rebuilds since reset
  double rebuild_seconds = 0;      // host wall time spent in rebuilds since reset (synchronised)
  long long active_spheres = 0;    // spheres in the current neighbour structure
  long long list_capacity = 0;     // neighbour slots per sphere (column-major list)
  long long list_entries = 0;      // neighbour entries (full list: each pair twice), outer list
  long long inner_entries = 0;     // entries of the pruned list the force kernel reads (at the last prune)
  long long prunes = 0;            // prunes since the backend was created
  long long cells = 0;             // cells of the current grid
  std::size_t device_bytes = 0;    // bytes the backend holds on the device
  std::size_t step_bytes = 0;      // bytes one step must move through device memory (model, see NOTES.md)
  std::string device_name;
  // Rigid path (path == "rigid"): platelet pairs within bounding reach, rows (sphere a of i with a partner in
  // j), template sphere pairs listed; batches whose validity check failed and were replayed step by step.
  std::string path;
  long long platelet_pairs = 0, rows = 0, replays = 0, batches = 0;
  long long inner_rows = 0;        // rows the step reads (the pruned rows at the last prune; else rows)
  // Host mirrors packed (report(), download()): with their own round trip, and with an advance's last batch.
  long long mirror_round_trips = 0, mirror_with_batch = 0;
  // Steps run in batches, and of them those whose poses the rows kernel formed (backend.cuda.poses).
  long long batched_steps = 0, steps_poses_in_rows = 0;
  // Rigid rebuilds whose narrow fill placed the count pass's stashed rows, and those that searched again
  // (backend.cuda.narrow).
  long long narrow_placed = 0, narrow_searched = 0;
  // Step graphs captured (or updated in place), and the rebuilds after which they had to be (slots or buffers changed).
  long long captures = 0, graph_key_changes = 0;
  long long skin_changes = 0;      // the rigid rows' skin changed (adaptive skin, replays)
  double fp64_per_step = 0;        // double-precision operations one step needs (model, see NOTES.md)
};

std::unique_ptr<Backend> make_cuda_backend(const CudaOptions& options);
// Throws std::invalid_argument when b is not a CUDA backend.
CudaStats stats(Backend& b);
void reset_stats(Backend& b);

// Device-to-device copy bandwidth of the current device, bytes read + written per second (cudaMemcpy D2D
// of `bytes`, best of `repeats`).
double copy_bandwidth(std::size_t bytes = std::size_t(1) << 30, int repeats = 10);
std::string device_name();
// Free and total device memory, bytes.
void memory_info(std::size_t& free_bytes, std::size_t& total_bytes);

}  // namespace claydem::cuda
