// OpenMP CPU backend.
//
// Data. Platelet states in small arrays (a few thousand); the template (all variants) once, as 32-byte records
// (body-frame offset, radius with the sign of the kind). Nothing per sphere is stored or updated per step. At
// each rebuild (neighbours.cpp):
//  - a platelet broad phase: pairs (i < j, and every periodic image of j within reach) whose bounding spheres
//    come within 2 R_b + cutoff + skin + a margin of 10 skins (cell index over the centres; the margin makes new
//    pairs rare, so rebuilds follow the relative motion of the close pairs);
//  - per such platelet pair a lower bound on the separation of any of its sphere pairs (bounding spheres and
//    the slab of each thin disc); where it is below cutoff + skin, a narrow phase in i's body frame: the spheres
//    b of j that lie in i's slab and rim, each looked up in an in-plane cell grid of i's template variant
//    (built once per variant), give the template index pairs (a, b) within r_a + r_b + cutoff + skin;
//  - every platelet pair is kept, also with no entries (its relative motion is checked every step), with its
//    periodic shift, its relative pose at the rebuild and the relative motion that forces the next rebuild;
//  - per wall, the (platelet, sphere) items within reach of the wall.
// Per step (pair_forces.cpp): rotation matrices, then per platelet pair the relative pose (R, t) of j in i's
// frame once (rigid_pairs.hpp), the pair's entries pruned to cutoff + skin/5 when its own relative motion since
// the last prune calls for it (two-level list, per pair), and the sum over its entries of the template-pair
// force, from the template offsets directly: d = o_a - (R o_b + t). The pair's force and torque on i are summed
// in i's frame, j's torque follows from partner_torque(), both turn to world frame with R_i. Then the wall loop
// and the reduction; integrate.cpp: kicks and drifts. The step's cost follows the listed sphere pairs and the
// platelet pairs, not the sphere count.
//
// Thread mapping: platelet pairs are split over threads in equal shares of list entries (fixed at the
// rebuild), wall items in equal contiguous shares; each thread reduces into its own per-platelet force/torque
// accumulator, and the accumulators are summed in thread order, so results are bitwise reproducible for a fixed
// thread count (no atomics anywhere). Loops over platelets, and all of a step's force work below a threshold,
// run on one thread.
#pragma once
#include <cstddef>
#include <cstdint>
#include <vector>

#include "cell_index.hpp"
#include "claydem/backend.hpp"
#include "claydem/cpu_api.hpp"
#include "claydem/rigid_pairs.hpp"

namespace claydem::cpu {

// A 32-byte template sphere record: body-frame offset and w = radius (face sphere) or -radius (edge sphere).
struct alignas(32) Sphere4 {
  double x, y, z, w;
};

// The pair kernel the loop runs: the widest of backend.cpu.simd and what the CPU has.
enum class Simd { None = 0, Avx2 = 1, Avx512 = 2 };
const char* to_string(Simd s);
bool cpu_has_avx2();    // AVX2 + FMA (pair_forces.cpp)
bool cpu_has_avx512();  // AVX-512 F, DQ, VL and AVX2

class CpuBackend final : public Backend {
 public:
  explicit CpuBackend(const BackendOptions& options = BackendOptions{});
  // "cpu (<simd>, <prune|no prune>, law <form>)": the modes that ran, for the provenance lines.
  std::string name() const override;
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
  std::string time_ledger() const override;

  const PhaseTimes& phase_times() const { return times_; }
  void reset_phase_times() { times_ = PhaseTimes{}; }
  // Bytes held by the backend's buffers (capacity, not size).
  std::size_t memory_bytes() const;
  // Bytes of the buffers a force step reads or writes, each counted once (platelet state, rotation matrices,
  // platelet-pair records and poses, the pruned entries the pair loop reads, accumulators, wall items, and the
  // template records of the variants in use). A count from the data structures, not a measured traffic.
  std::size_t step_bytes() const;
  // Platelet pairs in the list (broad phase), and those of them with sphere entries.
  long long candidate_pairs() const { return static_cast<long long>(pairs_.size()); }
  long long pairs_with_entries() const;
  // Entries of the pruned lists the pair loop reads now, and per-pair prunes since initialize().
  long long pruned_pairs() const;
  long long prunes() const;
  // Switch the per-pair pruning off (the pair loop then reads the full list; for measuring whether it pays;
  // also backend.cpu.prune = false).
  void set_pruning(bool on) { pruning_ = on; }
  Simd simd() const { return simd_; }
  LawForm law_form_used() const { return general_law_ ? LawForm::General : law_form(law_); }

 private:
  // neighbours.cpp
  bool needs_rebuild();
  void rebuild();
  void build_template_grids();
  void narrow_phase(int pair, std::vector<std::uint16_t>& ea, std::vector<std::uint16_t>& eb) const;
  void build_wall_lists();
  void prune_pair(int pair, const RelPose& P);
  // pair_forces.cpp
  void evaluate(bool want_energy, double* energy);
  bool update_poses(bool all_pairs);
  template <int Law>
  void pair_loop(int tid, double* acc, long long& inter, long long& clamped);
  void pair_loop_energy(int tid, double* acc, long long& inter, double& energy) const;
  template <bool Energy>
  void wall_loop(int tid, double* acc, double* wall_acc, long long& pairs, long long& clamped, double& energy) const;
  void reset_guards();

  BackendSetup setup_;
  LawTable law_;
  std::vector<Wall> walls_;
  int threads_ = 1;
  bool pruning_ = true;
  bool general_law_ = false;  // backend.law = "general": law_force for any exponents even for 6/5
  Simd simd_ = Simd::None;
  // Template constants for the slab tests: largest |z| and in-plane radius of the sphere centres.
  double tmpl_zc_ = 0, tmpl_rhoc_ = 0;
  // The template, all variants: tmpl4_[v * count + s].
  std::vector<Sphere4> tmpl4_;
  // In-plane cell grid of each variant's sphere centres (body frame, cells of 2 max_radius + cutoff + skin):
  // the narrow phase looks up the 3 x 3 cells around a partner sphere.
  struct TemplateGrid {
    double x0 = 0, y0 = 0, h = 1;
    int nx = 1, ny = 1;
    std::vector<int> start;               // nx * ny + 1
    std::vector<std::uint16_t> sphere;    // template indices, cell by cell
    // Coarse clusters of the same spheres (squares of kClusterSize): centre and radius (largest centre distance
    // plus sphere radius) in bound, members in cluster_sphere[cluster_start[c] .. cluster_start[c+1]). The
    // narrow phase drops a whole cluster of j that cannot reach i's slab and rim.
    std::vector<Sphere4> bound;
    std::vector<int> cluster_start;
    std::vector<std::uint16_t> cluster_sphere;
  };
  std::vector<TemplateGrid> grid_;

  // Platelets.
  std::vector<Vec3> pos_, vel_, angmom_, force_, torque_;
  std::vector<Quat> quat_;
  std::vector<Mat3> rot_;            // rotation matrices of the current poses
  std::vector<int> id_;
  std::vector<int> offset_base_;     // index of the platelet's template variant in tmpl4_ / tmpl.offset
  std::vector<double> contact_sum_;  // sum |f| per platelet
  std::vector<Vec3> ref_pos_;        // poses at the last rebuild
  std::vector<Quat> ref_quat_;
  std::vector<Wall> ref_walls_;      // walls at the last rebuild
  std::vector<double> disp_;         // displacement bound of each platelet since the last rebuild (needs_rebuild)

  // Platelet pairs (i < j, one record per periodic image of j within reach), sorted by (i, j, shift).
  struct PlatePair {
    int i, j;
    Vec3 shift;           // whole periods added to x_j (its image)
    long long start;      // first entry in ent_a_/ent_b_ (outer list) and in prn_a_/prn_b_ (pruned copy)
    int n_outer, n_pruned;
    double threshold;     // relative motion of j in i's frame that forces a rebuild (>= skin)
    Quat ref_q;           // relative orientation conj(q_i) q_j and position t at the rebuild
    Vec3 ref_t;
    Quat prune_q;         // the same at the pair's last prune
    Vec3 prune_t;
    long long prunes;
  };
  std::vector<PlatePair> pairs_;
  long long prunes_done_ = 0;  // per-pair prunes of the pairs of earlier rebuilds
  // Per step, per pair: the relative pose (R, t) and the relative orientation.
  std::vector<RelPose> pose_;
  std::vector<Quat> rel_q_;
  // Outer list: template index pairs (a of i, b of j) within cutoff + skin at the rebuild, per pair in the
  // narrow phase's order (cluster by cluster of j's template); and its pruned copy (entries within cutoff +
  // inner skin at the pair's last prune, same order).
  std::vector<std::uint16_t> ent_a_, ent_b_, prn_a_, prn_b_;
  std::vector<int> pair_split_;  // thread th takes pairs [pair_split_[th], pair_split_[th+1]): equal entries
  // Wall items: (wall, platelet, template sphere) within reach of the wall, sorted by wall then platelet.
  struct WallItem {
    int wall, plate, sphere;
  };
  std::vector<WallItem> wall_items_;
  // Per platelet and wall: the displacement of the platelet plus the motion of the wall that forces a rebuild.
  std::vector<double> wall_threshold_;
  std::vector<unsigned char> plate_active_;  // platelets with sphere-level work (list entries or wall items)

  std::vector<double> acc_;       // threads x platelets x 7
  std::vector<double> wall_acc_;  // threads x walls x 4
  std::vector<Vec3> wall_force_, wall_force_sum_;
  std::vector<double> wall_normal_, wall_normal_sum_;
  int wall_force_samples_ = 0;
  long long steps_ = 0, rebuilds_ = 0, interacting_ = 0, wall_pairs_ = 0;
  // Guards (StepReport), accumulated since reset_guards().
  long long guard_clamped_ = 0;
  bool guard_nonfinite_ = false;
  bool forces_valid_ = false;
  Vec3 last_gravity_{0, 0, 0};
  PhaseTimes times_;
};

}  // namespace claydem::cpu
