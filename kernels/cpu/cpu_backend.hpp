// OpenMP CPU backend.
//
// Data. Platelet states in small arrays (a few thousand). At each neighbour-list rebuild (neighbours.cpp):
//  - a platelet broad phase: pairs whose bounding spheres come within reach (cell index over centres), then a
//    slab test (each platelet is a thin disc: the other's extent along its normal must reach its slab);
//  - candidate spheres: those of a candidate pair that lie inside the partner's slab and rim, within reach;
//  - candidate spheres binned into cells sorted by Morton code (CellIndex) for the search; a half Verlet list
//    (CSR, b > a) between spheres of different platelets, rows sorted by the platelet of b, each entry with
//    its periodic shift;
//  - the listed spheres (those with at least one list entry) compacted, platelet by platelet in template
//    order, into the per-sphere buffers the force loop reads; spheres with nothing nearby cost nothing;
//  - per wall, the (platelet, sphere) items within reach of the wall.
// Per step (pair_forces.cpp): rotation matrices and lever arms of the listed spheres, the list pruned to
// cutoff + skin/5 when due (two-level Verlet list), the pair loop, the wall loop, the reduction;
// integrate.cpp: kicks and drifts.
//
// Thread mapping: the pair loop splits list rows over threads in equal shares of list entries, the wall loop
// splits wall items likewise; each thread reduces into its own per-platelet force/torque accumulator, and the
// accumulators are summed in thread order, so results are bitwise reproducible for a fixed thread count (no
// atomics anywhere). Loops over platelets, and all of a step's force work below a threshold, run on one thread.
#pragma once
#include <cstddef>
#include <vector>

#include "cell_index.hpp"
#include "claydem/backend.hpp"

namespace claydem::cpu {

// A 32-byte sphere record of the per-step buffers (position and radius, or lever arm).
struct alignas(32) Sphere4 {
  double x, y, z, w;
};

// Wall-clock seconds spent in each phase since initialize() (for bench/bench_cpu; omp_get_wtime per phase).
struct PhaseTimes {
  double check = 0;      // needs_rebuild()
  double rebuild = 0;    // broad phase, sorting, neighbour and wall lists
  double positions = 0;  // rotation matrices, sphere positions and lever arms
  double prune = 0;      // dynamic pruning of the list (prune check included in check)
  double pairs = 0;      // sphere-sphere forces
  double walls = 0;      // sphere-wall forces
  double reduce = 0;     // per-thread accumulators to platelet forces
  double integrate = 0;  // kicks and drifts
};

class CpuBackend final : public Backend {
 public:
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

  const PhaseTimes& phase_times() const { return times_; }
  void reset_phase_times() { times_ = PhaseTimes{}; }
  // Bytes held by the backend's buffers (capacity, not size).
  std::size_t memory_bytes() const;
  // Spheres in the per-step buffers (those with a list entry) and platelet pairs passing the broad phase.
  int listed_spheres() const { return static_cast<int>(s_plate_.size()); }
  long long candidate_pairs() const { return candidate_pairs_; }
  // Entries of the pruned list the pair loop reads, and prunes so far.
  long long pruned_pairs() const { return static_cast<long long>(nbr_.size()); }
  long long prunes() const { return prunes_; }

 private:
  // neighbours.cpp
  bool needs_rebuild() const;
  void rebuild();
  void broad_phase(std::vector<std::pair<int, int>>& pairs) const;
  void build_wall_lists();
  double inner_skin() const;
  bool needs_prune() const;
  void prune();
  // pair_forces.cpp
  void evaluate(bool want_energy, double* energy);
  void update_sphere_positions();
  template <bool Periodic, bool Energy>
  void pair_loop(int tid, double* acc, long long& inter, double& energy) const;
  template <bool Periodic, int Law>
  void pair_loop_chunked(int tid, double* acc, long long& inter);
  template <bool Energy>
  void wall_loop(int tid, double* acc, double* wall_acc, long long& pairs, double& energy) const;

  BackendSetup setup_;
  LawTable law_;
  std::vector<Wall> walls_;
  int threads_ = 1;
  // Template constants for the slab tests: largest |z| and in-plane radius of the sphere centres.
  double tmpl_zc_ = 0, tmpl_rhoc_ = 0;

  // Platelets.
  std::vector<Vec3> pos_, vel_, angmom_, force_, torque_;
  std::vector<Quat> quat_;
  std::vector<Mat3> rot_;            // rotation matrices of the current poses
  std::vector<int> id_;
  std::vector<int> offset_base_;     // index of the platelet's template variant in tmpl.offset
  std::vector<double> contact_sum_;  // sum |f| per platelet
  std::vector<Vec3> ref_pos_;        // poses at the last rebuild
  std::vector<Quat> ref_quat_;
  std::vector<Wall> ref_walls_;      // walls at the last rebuild

  // Listed spheres, platelet by platelet (see rebuild()). Per sphere one 32-byte record of lever arm and radius,
  // so the pair loop's gather of sphere b touches one cache line; its position is its platelet's centre (pos_)
  // plus the lever arm, and separations are formed from centre and lever differences (pair_forces.cpp).
  std::vector<Sphere4> s_lev_;  // lever arm (world offset from the platelet centre) and radius
  std::vector<int> s_plate_, s_tmpl_;
  std::vector<unsigned char> s_kind_;
  // Periodic boxes: at a rebuild every platelet centre is shifted by whole periods into the box (img_) for the
  // cell search, and each list entry records the whole-period shift of b's unwrapped position that is its
  // minimum image (an index into img_table_). Between rebuilds no pair moves by half a period, so it stays right.
  std::vector<Vec3> img_;
  std::vector<double> img_table_;  // 3 per shift
  // Half neighbour list (pruned, see prune()): for sorted sphere a, entries nbr_[nbr_start_[a] .. nbr_start_[a+1]) are b > a, sorted
  // by the platelet of b, then b; nbr_img_ is the shift of each entry.
  std::vector<long long> nbr_start_;
  std::vector<int> nbr_;
  std::vector<unsigned char> nbr_img_;
  // The outer list (cutoff + skin at the rebuild), same layout; nbr_* above is its pruned copy.
  std::vector<long long> outer_start_;
  std::vector<int> outer_nbr_;
  std::vector<unsigned char> outer_img_;
  std::vector<Vec3> prune_pos_;  // poses at the last prune
  std::vector<Quat> prune_quat_;
  bool prune_due_ = true;
  long long prunes_ = 0;
  std::vector<int> owner_;       // row (sphere a) of each list entry
  long long chunk_cap_ = 0;      // list entries per chunk of the pair loop (>= the longest row)
  std::vector<double> scratch_;  // threads x chunk_cap_ x 5: per-entry results of the pair loop's first pass
  std::vector<int> row_split_;  // thread th takes rows [row_split_[th], row_split_[th+1]): equal list entries
  // Wall items: (wall, platelet, template sphere) within reach of the wall, sorted by wall then platelet.
  struct WallItem {
    int wall, plate, sphere;
  };
  std::vector<WallItem> wall_items_;
  std::vector<unsigned char> plate_active_;  // platelets with sphere-level work (list or wall items)
  long long candidate_pairs_ = 0;

  std::vector<double> acc_;       // threads x platelets x 7
  std::vector<double> wall_acc_;  // threads x walls x 4
  std::vector<Vec3> wall_force_, wall_force_sum_;
  std::vector<double> wall_normal_, wall_normal_sum_;
  int wall_force_samples_ = 0;
  long long steps_ = 0, rebuilds_ = 0, interacting_ = 0, wall_pairs_ = 0;
  bool forces_valid_ = false;
  Vec3 last_gravity_{0, 0, 0};
  PhaseTimes times_;
};

}  // namespace claydem::cpu
