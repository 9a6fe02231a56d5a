// The CPU backend's public entry points beyond the common Backend interface: its factory with options, and the
// statistics bench/bench_cpu prints. Its data model is in kernels/cpu/cpu_backend.hpp (private).
#pragma once
#include <cstddef>
#include <memory>
#include <string>

#include "claydem/backend.hpp"

namespace claydem::cpu {

// Wall-clock seconds spent in each phase since initialize() or reset_stats() (omp_get_wtime per phase).
struct PhaseTimes {
  double check = 0;      // rebuild decision (relative motion of the platelet pairs, centres, walls)
  double rebuild = 0;    // broad phase, narrow phase, wall lists
  double positions = 0;  // rotation matrices and the relative poses of the platelet pairs
  double prune = 0;      // not timed separately: per-pair pruning runs inside the pair loop (counted in pairs)
  double pairs = 0;      // sphere-sphere forces (and the per-pair prunes)
  double walls = 0;      // sphere-wall forces
  double reduce = 0;     // per-thread accumulators to platelet forces
  double integrate = 0;  // kicks and drifts
};

struct CpuStats {
  PhaseTimes times;
  long long candidate_pairs = 0;     // platelet pairs in the list (broad phase)
  long long pairs_with_entries = 0;  // of them, those with template sphere pairs listed
  long long loop_entries = 0;        // entries the pair loop reads now (pruned lists, or the outer ones)
  long long prunes = 0;              // per-pair prunes since initialize()
  // Bytes of the buffers a force step reads or writes, each counted once: a count from the data structures, not a
  // measured traffic (kernels/cpu/cpu_backend.hpp, step_bytes()).
  std::size_t step_bytes = 0;
  std::size_t memory_bytes = 0;      // bytes held by the backend's buffers (capacity)
  std::string simd;                  // the pair kernel that runs: "avx512", "avx2" or "none"
};

// backend.cpu.simd, backend.cpu.prune, backend.law (defaults for absent keys).
std::unique_ptr<Backend> make_backend(const BackendOptions& options);
// Throw std::invalid_argument when b is not a CPU backend.
CpuStats stats(const Backend& b);
void reset_stats(Backend& b);

}  // namespace claydem::cpu
