// OpenMP CPU backend. Data: platelet states (AoS of small structs, a few thousand), active spheres in
// structure-of-arrays buffers sorted by the Morton code of their cell, a half Verlet list (CSR) between
// spheres of different platelets, and per-wall lists of platelets near that wall.
//
// Thread mapping: pair forces are split over sorted spheres with a static schedule; each thread reduces
// into its own per-platelet force/torque accumulator, and the accumulators are summed in thread order, so
// results are bitwise reproducible for a fixed thread count (no atomics anywhere).
#pragma once
#include <vector>

#include "cell_index.hpp"
#include "claydem/backend.hpp"

namespace claydem::cpu {

// Wall-clock seconds spent in each phase since initialize() (for bench/bench_cpu; omp_get_wtime per phase).
struct PhaseTimes {
  double check = 0;      // needs_rebuild()
  double rebuild = 0;    // broad phase, sorting, neighbour lists
  double positions = 0;  // sphere positions and lever arms from the platelet poses
  double pairs = 0;      // sphere-sphere forces
  double walls = 0;      // sphere-wall forces
  double reduce = 0;     // per-thread accumulators to platelet forces
  double integrate = 0;  // kicks and drifts
};

class CpuBackend final : public Backend {
 public:
  const PhaseTimes& phase_times() const { return times_; }
  void reset_phase_times() { times_ = PhaseTimes{}; }
  // Bytes held by the backend's buffers (capacity, not size).
  std::size_t memory_bytes() const;

  std::string name() const override { return "cpu"; }
  void initialize(const BackendSetup& setup, const PlateletState& state) override;
  void upload(const PlateletState& state) override;
  void download(PlateletState& state) override;
  void set_walls(const std::vector<Wall>& walls) override;
  std::vector<Wall> walls() const override { return walls_; }
  void compute_forces() override;
  void advance(int n_steps, const Dynamics& dyn) override;
  void scale_velocities(double factor) override;
  StepReport report() override;
  double potential_energy() override;

 private:
  bool needs_rebuild() const;
  void rebuild();
  void update_sphere_positions();
  void evaluate(bool want_energy, double* energy);

  BackendSetup setup_;
  LawTable law_;
  std::vector<Wall> walls_;
  int threads_ = 1;

  // Platelets.
  std::vector<Vec3> pos_, vel_, angmom_, force_, torque_;
  std::vector<Quat> quat_;
  std::vector<int> id_;
  std::vector<double> contact_sum_;  // sum |f| per platelet
  std::vector<Vec3> ref_pos_;        // poses at the last rebuild
  std::vector<Quat> ref_quat_;
  std::vector<double> ref_wall_pos_;  // plane offsets at the last rebuild

  // Active spheres, Morton-sorted (structure of arrays).
  std::vector<int> s_plate_, s_tmpl_;
  std::vector<unsigned char> s_kind_;
  std::vector<double> s_rad_;
  std::vector<double> s_x_, s_y_, s_z_;     // world positions
  std::vector<double> s_ox_, s_oy_, s_oz_;  // lever arms (world offset from the platelet centre)
  // Half neighbour list: for sorted sphere a, entries nbr_[nbr_start_[a] .. nbr_start_[a+1]) are b > a.
  std::vector<long long> nbr_start_;
  std::vector<int> nbr_;
  // Platelets within reach of each wall.
  std::vector<std::vector<int>> wall_plates_;
  std::vector<unsigned char> plate_active_;

  std::vector<double> acc_;  // threads x platelets x 7
  std::vector<Vec3> wall_force_, wall_force_sum_;
  std::vector<double> wall_normal_, wall_normal_sum_;
  int wall_force_samples_ = 0;
  long long steps_ = 0, rebuilds_ = 0, interacting_ = 0, wall_pairs_ = 0;
  bool forces_valid_ = false;
  Vec3 last_gravity_{0, 0, 0};
  PhaseTimes times_;
};

}  // namespace claydem::cpu
