// The total energy of an undamped run, sampled as it advances: what the step's error does to E = kinetic +
// potential (bench/bench_energy_drift, tests/test_energy_drift.cpp).
#pragma once
#include "claydem/backend.hpp"

namespace claydem {

struct EnergyTrace {
  double e0 = 0;       // E before the first step
  double max_dev = 0;  // the largest |E - E0| over the samples
  double drift = 0;    // the least-squares slope of E(t) over the samples, times the time run
  double peak_ke = 0;  // the largest kinetic energy sampled
  long long peak_pairs = 0, steps_done = 0;
  bool blew_up = false;  // stopped: E turned non-finite or left blowup_factor x its scale
};

// Advances `b` (initialized) by `steps` steps of dyn in blocks of `every`, sampling E after each block. With
// blowup_factor > 0 the run stops once |E - E0| exceeds blowup_factor x max(|E0|, KE0).
EnergyTrace trace_energy(Backend& b, const Dynamics& dyn, long long steps, long long every, double blowup_factor = 0);

}  // namespace claydem
