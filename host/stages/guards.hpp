// Divergence guards of the run driver. A run that has diverged must stop at once, say where and why, and
// leave the last good checkpoint as it was; it must never go on writing a physically meaningless state.
//
// What is checked (host/stages/run_guards.cpp calls these for the stage loops):
//   after every advance() batch, from the backend's StepReport (O(1) on the host):
//     - non-finite kinetic energy or speed, or the backend's own non-finite flag;
//     - sphere pairs evaluated below law r_min (the clamped region: platelets overlap);
//     - a per-platelet or per-wall sum outside the backend's accumulator range (fixed-point mode);
//     - the fastest platelet moving more than max_step_displacement per step;
//   at every check, from the downloaded state (O(platelets)):
//     - non-finite positions, orientations, velocities or angular momenta;
//     - a platelet centre outside its container (beyond a plane or the cylinder by more than the cutoff);
//     - a platelet turning so fast that its rim moves more than max_step_displacement per step;
//     - the mechanical energy (kinetic + interaction + gravity) growing by more than the work the moving
//       platens did plus a tolerance (damping and velocity scaling only remove energy).
// The per-step bound: max_step_displacement = 0.5 s0 (s0 the platelet-level FF equilibrium separation, the
// width of the well that the integrator must resolve), or 0.1 cutoff when the law has no equilibrium.
#pragma once
#include <stdexcept>
#include <string>
#include <vector>

#include "claydem/backend.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

// `claydem run` exits with this code when a guard trips (1: other errors, 2: bad input, 75: stopped,
// resumable).
constexpr int kExitDiverged = 3;

class DivergenceError : public std::runtime_error {
 public:
  DivergenceError(const std::string& message, long long step, std::vector<int> ids)
      : std::runtime_error(message), step_(step), ids_(std::move(ids)) {}
  long long step() const { return step_; }
  const std::vector<int>& platelet_ids() const { return ids_; }

 private:
  long long step_;
  std::vector<int> ids_;
};

enum class GuardKind { NonFinite, Clamped, SumRange, Speed, Spin, Outside, Energy, BackendFailure };

struct GuardFinding {
  GuardKind kind;
  std::string what;        // one line, with the numbers
  std::vector<int> ids;    // stable platelet ids concerned (may be empty: the report does not say which)
};

struct GuardLimits {
  double dt = 0;                     // us, the stage's step
  double max_step_displacement = 0;  // um per step
  double cutoff = 0, r_min = 0;      // um, of the law
};

double step_displacement_limit(double s0_ff, double cutoff);

// The report checks (cheap; every batch).
std::vector<GuardFinding> check_report(const StepReport& r, const GuardLimits& lim);

// The state checks (at checks). Ids reported are the stable ids of the state.
std::vector<GuardFinding> check_state(const PlateletState& s, const std::vector<Wall>& walls, const Box& box,
                                      const PlateletTemplate& t, const GuardLimits& lim);

// Platelet pairs (stable ids) whose closest sphere pair is nearer than `gap` (brute force with each
// platelet's own template variant; for the diagnosis only). At most max_pairs are returned.
std::vector<std::pair<int, int>> platelet_pairs_closer_than(const PlateletTemplate& t, const PlateletState& s,
                                                            const Box& box, double gap, int max_pairs = 8);

// Mechanical energy bookkeeping between checks: the energy may grow only by the work the moving walls did.
struct EnergyLedger {
  bool have = false;
  double energy = 0;       // fJ at the last check: kinetic + interaction + gravity potential
  double kinetic = 0, potential = 0;
  double wall_work = 0;    // fJ done on the platelets by moving walls since the last check
  void reset() { have = false; wall_work = 0; }
};

// Gravity potential of a state, fJ: -sum m g.x.
double gravity_potential(const PlateletState& s, double mass, Vec3 gravity);

// The excess energy growth allowed between checks: 20% of the energy scale (|interaction| + kinetic + |work|)
// plus 1e-4 fJ per platelet. Returns a finding when E_now - E_prev - W exceeds it.
bool energy_grew_without_work(const EnergyLedger& prev, double kinetic_now, double potential_now, double gravity_now,
                              int platelets, std::string* what);

}  // namespace claydem
