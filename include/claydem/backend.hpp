// The interface every compute backend (OpenMP CPU, CUDA) implements. The host driver reaches kernels only
// through it; nothing here needs a CUDA header.
#pragma once
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

// Small reductions that cross to the host after a batch of steps.
struct StepReport {
  long long steps_done = 0;          // steps since the backend was initialised
  double kinetic_energy = 0;         // fJ, translational + rotational
  double max_speed = 0;              // um/us, largest platelet centre speed
  double sum_net_force = 0;          // nN, sum over platelets of |net force| (interactions + walls + gravity)
  double sum_contact_force = 0;      // nN, sum over platelets of sum |pair force| (interactions + walls)
  long long interacting_pairs = 0;   // sphere pairs inside the cutoff (inter-platelet)
  long long wall_pairs = 0;          // sphere-wall pairs inside the cutoff
  long long list_pairs = 0;          // neighbour-list entries
  int active_platelets = 0;          // platelets with a broad-phase neighbour or a wall nearby
  long long rebuilds = 0;            // neighbour-list rebuilds so far
  std::vector<Vec3> wall_force;      // nN, force exerted BY the platelets ON each wall, last step
  std::vector<Vec3> wall_force_mean; // same, averaged over the last advance() call
  // Sum over each wall's sphere contacts of the law's normal force (repulsion > 0): the wall's normal load.
  // For a cylinder the vector sum cancels; this scalar is what the radial stress needs.
  std::vector<double> wall_normal, wall_normal_mean;
  // Guards, over the steps of the last advance() call (or the last force evaluation when none ran):
  long long clamped_pairs = 0;    // sphere-sphere and sphere-wall evaluations at a separation below law r_min
  bool nonfinite = false;         // a non-finite force, torque, position or velocity was produced
  bool sum_out_of_range = false;  // a per-platelet or per-wall sum left the backend's accumulator range
  double max_contact_sum = 0;     // nN, largest per-platelet sum of |pair force| (walls included), last step
  // Unbalanced-force ratio (0 in static equilibrium, ~1 in free motion).
  double unbalanced_ratio() const { return sum_contact_force > 0 ? sum_net_force / sum_contact_force : 1.0; }
};

struct BackendSetup {
  PlateletTemplate tmpl;
  LawTable law;
  Box box;
  std::vector<Wall> walls;
  NeighbourParams neighbours;
  int threads = 0;  // CPU only; 0 = OpenMP default
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string name() const = 0;
  virtual void initialize(const BackendSetup& setup, const PlateletState& state) = 0;
  // Replace platelet states (e.g. after velocity scaling or resume); neighbour lists are rebuilt.
  virtual void upload(const PlateletState& state) = 0;
  virtual void download(PlateletState& state) = 0;
  virtual void set_walls(const std::vector<Wall>& walls) = 0;
  virtual std::vector<Wall> walls() const = 0;
  // Forces and torques of the current configuration (rebuilding lists if needed).
  virtual void compute_forces() = 0;
  // n velocity-Verlet steps; walls move with their speeds.
  virtual void advance(int n_steps, const Dynamics& dyn) = 0;
  virtual void scale_velocities(double factor) = 0;
  virtual StepReport report() = 0;
  // Total interaction energy (pairs + walls), fJ, of the current configuration; for tests and output.
  virtual double potential_energy() = 0;
  // The tangent stiffness (nN/um) of wall `w` against the platelets in the current configuration, as
  // wall_tangent_stiffness (host/stages/servo.hpp) forms it from a download: the sum over the sphere-wall
  // interactions within the cutoff of the law's stiffness, its stiffening terms only. A backend that forms it
  // beside its state (the CUDA backend, with the host mirror each advance's last batch packs) returns it; the
  // others return NaN and the caller downloads the state. stiffness_wall(w) names the wall ahead (the servo's, at
  // a compress stage's start; -1: none), so that each advance's mirror carries it without a round trip of its own.
  virtual void stiffness_wall(int /*w*/) {}
  virtual double wall_stiffness(int /*w*/) { return std::numeric_limits<double>::quiet_NaN(); }
  // Where the backend's host wall time went since it was created (one line per category, for run.log); empty
  // when the backend keeps no such ledger.
  virtual std::string time_ledger() const { return {}; }
};

// How a backend computes: the case's [backend] section (read by host/case.cpp from the registry,
// include/claydem/backend_registry.hpp), written into case.resolved.toml; the backend's name() says which modes ran.
struct BackendOptions {
  std::string name = "auto";  // backend.name: "auto" or a registered backend
  std::string law = "auto";   // backend.law: "auto" (exponents 6/5 compiled in when the case has them) or "general"
  // Per-backend modes, keyed "<backend>.<key>" (backend.cuda.precision = "mixed" is modes["cuda.precision"]); a
  // backend takes the registry's default for a key that is absent.
  std::map<std::string, std::string> modes;
  std::string mode(const std::string& backend, const std::string& key, const std::string& fallback) const {
    auto it = modes.find(backend + "." + key);
    return it == modes.end() ? fallback : it->second;
  }
};

// Factories with the default modes (tests); the registry's factories take the options.
std::unique_ptr<Backend> make_cpu_backend();
std::unique_ptr<Backend> make_cpu_backend(const BackendOptions& options);
// Null when claydem was built without CUDA or no device is present.
std::unique_ptr<Backend> make_cuda_backend();
std::unique_ptr<Backend> make_cuda_backend(const BackendOptions& options);
bool cuda_backend_available();

}  // namespace claydem
