// The CUDA backend: platelet state, the template, the Morton-sorted active spheres and their neighbour list
// live on the device; the host keeps the walls (they move by a few bytes a step), decides rebuilds from a
// 4-byte flag and reads back only small reductions. Step: kick + drift (+ rebuild flag), [rebuild],
// positions, pair forces, wall forces, finish + kick. Kernels are in neighbours.cu, pair_forces.cu,
// integrate.cu. That is the sphere path (the default); the rigid path (backend.cuda.path = "rigid": no sphere
// positions, template pairs per platelet pair, steps in CUDA graphs) is driven from here too, its kernels in
// rigid_pairs.cu.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <iterator>
#include <string>
#include <memory>
#include <vector>

#include "cuda_api.hpp"
#include "cuda_check.hpp"
#include "device_array.hpp"
#include "device_algorithms.cuh"
#include "kernels.hpp"
#include "rigid_kernels.hpp"

namespace claydem::cuda {

namespace {

using Clock = std::chrono::steady_clock;

// Adds the wall time of its scope to a ledger entry.
struct ScopeTimer {
  double& total;
  Clock::time_point t0 = Clock::now();
  explicit ScopeTimer(double& t) : total(t) {}
  ~ScopeTimer() { total += std::chrono::duration<double>(Clock::now() - t0).count(); }
};

class CudaBackend final : public Backend {
 public:
  explicit CudaBackend(const CudaOptions& o) : opt_(o), prune_enabled_(o.prune) {
    CLAYDEM_CUDA(cudaSetDevice(o.device));
    CLAYDEM_CUDA(cudaStreamCreateWithFlags(&stream_, cudaStreamNonBlocking));
    CLAYDEM_CUDA(cudaMallocHost(&pinned_, 64 * sizeof(unsigned long long)));
    CLAYDEM_CUDA(cudaEventCreate(&batch_start_));
    CLAYDEM_CUDA(cudaEventCreate(&batch_end_));
    for (cudaEvent_t& e : rebuild_events_) CLAYDEM_CUDA(cudaEventCreate(&e));
    cudaDeviceProp prop;
    CLAYDEM_CUDA(cudaGetDeviceProperties(&prop, o.device));
    device_name_ = prop.name;
    sm_count_ = prop.multiProcessorCount;
  }
  ~CudaBackend() override {
    cudaStreamSynchronize(stream_);
    for (StepGraph& g : step_graphs_)
      if (g.exec) cudaGraphExecDestroy(g.exec);
    cudaFreeHost(pinned_);
    if (mirror_host_) cudaFreeHost(mirror_host_);
    cudaEventDestroy(batch_start_);
    cudaEventDestroy(batch_end_);
    for (cudaEvent_t e : rebuild_events_) cudaEventDestroy(e);
    cudaStreamDestroy(stream_);
  }

  std::string name() const override {
    return "cuda (" + to_string(opt_.precision) + ", " + to_string(opt_.reduction) +
           (rigid_ ? (opt_.rows_entries ? ", rigid, entries" : opt_.rows_prefetch ? ", rigid, prefetch" : ", rigid") : ", sphere") +
           (rigid_ && !opt_.fused_step ? ", split step" : "") +
           (rigid_ && opt_.fused_step && !opt_.overlap ? ", no overlap" : "") +
           (rigid_ && opt_.fused_step && !opt_.walls_in_rows ? ", walls with poses" : "") +
           (rigid_ && walls_in_rows() && opt_.poses == CudaOptions::PosePlace::Rows ? ", poses in rows" : "") +
           (rigid_ && walls_in_rows() && opt_.poses == CudaOptions::PosePlace::Kernel ? ", pose kernel" : "") +
           (rigid_ && opt_.fused_step && !opt_.scatter_in_finish ? ", scatter kernel" : "") +
           (rigid_ && !opt_.narrow_stash ? ", narrow search" : "") +
           (opt_.general_law ? ", law general" : "") + ")";
  }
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
  void stiffness_wall(int w) override { stiffness_wall_ = w; }
  double wall_stiffness(int w) override;

  CudaStats stats() const;
  void reset_stats() {
    stat_steps_ = 0;
    stat_rebuilds_ = 0;
    stat_rebuild_s_ = 0;
  }

 private:
  PlateletsView plate_view() const {
    return PlateletsView{n_,         pos_.get(),      vel_.get(),  angmom_.get(), force_.get(), torque_.get(),
                         ref_pos_.get(), quat_.get(), ref_quat_.get(), rot_.get(), contact_.get(),
                         offset_base_.get(), prune_pos_.get(), prune_quat_.get()};
  }
  TemplateView tmpl_view() const {
    const PlateletTemplate& t = setup_.tmpl;
    return TemplateView{t_offset_.get(), t_off4_.get(), t_radius_.get(), t_kind_.get(), t.count(), tbits_, t.mass,
                        t.inertia, t.bounding_radius, t.max_radius};
  }
  RigidPairsView pairs_view() const {
    RigidPairsView v{n_pairs_, pair_ij_.get(), pair_shift_.get(), pair_ref_q_.get(), pair_ref_t_.get(),
                     pair_pose_.get(), pair_acc_.get()};
    if (rigid_prune_) v.prune_q = pair_prune_q_.get(), v.prune_t = pair_prune_t_.get();
    v.lists = step_lists_.get();
    return v;
  }
  // The step's view: n is the pair slots (the pose blocks' and the scatter's grid), which change only when the pairs
  // outgrow them; the kernels take the live count from StepLists.
  RigidPairsView step_pairs_view() const {
    RigidPairsView v = pairs_view();
    v.n = std::max(pair_slots_, 1);
    return v;
  }
  // The rigid step's list sizes and skins on the device (StepLists), uploaded when they change (at a rebuild, a skin
  // change, a grown inner skin) and read by the step's kernels, so that the captured graphs stay valid.
  DeviceArray<StepLists> step_lists_;
  StepLists lists_uploaded_{};
  bool lists_uploaded_valid_ = false;
  void upload_step_lists() {
    if (!rigid_) return;
    StepLists l;
    l.n_pairs = n_pairs_;
    l.n_wall_items = n_wall_items_;
    l.skin = rigid_skin_;
    l.inner_skin = inner_skin();
    l.half_pair_skin = 0.5 * pair_skin();
    if (lists_uploaded_valid_ && std::memcmp(&l, &lists_uploaded_, sizeof l) == 0) return;
    step_lists_.upload(&l, 1, stream_);  // (pageable: staged before the call returns)
    lists_uploaded_ = l;
    lists_uploaded_valid_ = true;
  }
  // Slots the step's launches are sized by (grow-only: a rebuild whose lists fit them changes no launch): platelet
  // pairs (pose blocks, the scatter, the pair sums' stride), wall items (the wall blocks), and the pruned rows
  // (the rows kernel's grid and the partners' column stride) with their width in partners.
  int pair_slots_ = 0, item_slots_ = 0, inner_slots_ = 0, inner_width_ = 0;
  // What the captured step graphs were built with besides the device's StepLists: every buffer and size their
  // launches take. A rebuild recaptures them only when this changed (refresh_graphs_after_rebuild).
  struct GraphKey {
    const void* ptr[32];
    long long size[8];
  };
  GraphKey graph_key_{};
  bool graph_key_valid_ = false;
  GraphKey current_graph_key() const;
  void refresh_graphs_after_rebuild();
  // The pruned rows the step reads (rigid_prune_): the inner slots as their capacity and stride, the live count on the
  // device.
  RigidRowsView inner_rows_view() const {
    RigidRowsView v{std::max(inner_slots_, 1), inner_rows_.get(), opt_.partner_chunks ? nullptr : inner_nbr_rows_.get()};
    v.live = inner_live_.get();
    if (opt_.partner_chunks) v.chunk = inner_chunks_.get();
    return v;
  }
  double inner_skin() const { return rigid_prune_ ? inner_fraction_ * rigid_skin_ : 0.0; }
  RigidRowsView rows_view() const {
    RigidRowsView v{n_rows_, rows_.get(), rnbr_.get()};
    if (opt_.rows_entries) v.n_entries = n_entries_, v.entry_row = entry_row_.get(), v.entry_b = entry_b_.get();
    return v;
  }
  Snapshot snapshot_view() const {
    return Snapshot{snap_pos_.get(), snap_vel_.get(), snap_angmom_.get(), snap_force_.get(), snap_torque_.get(),
                    snap_quat_.get(), snap_contact_.get(), walls_snap_.get(), snap_wall_sum_.get()};
  }
  SpheresView sphere_view() const {  // the outer list (cutoff + skin at the last rebuild)
    return SpheresView{n_active_spheres_, ids_.get(), spos_.get(), count_.get(), nbr_.get(), cap_};
  }
  SpheresView force_view() const {  // the list the force kernel reads: the pruned one unless pruning is off
    if (!prune_enabled_) return sphere_view();
    return SpheresView{n_active_spheres_, ids_.get(), spos_.get(), inner_count_.get(), inner_nbr_.get(), cap_};
  }
  AccView acc_view() const {
    char* base = reinterpret_cast<char*>(acc_.get());
    AccView a;
    a.plate = base;
    a.wall = base + sizeof(double) * kAccStride * n_;
    a.counters = reinterpret_cast<unsigned long long*>(base + sizeof(double) * (kAccStride * n_ + kMaxWalls * kWallStride));
    a.energy = reinterpret_cast<double*>(a.counters + 4);
    return a;
  }
  size_t acc_words() const { return static_cast<size_t>(kAccStride) * n_ + kMaxWalls * kWallStride + 5; }
  WallsView walls_view() const;
  bool walls_need_rebuild() const;
  void rebuild();
  void prune();
  void evaluate(bool energy);
  // Rigid path (rigid_pairs.cu).
  void build_template_grid();
  void rebuild_rigid();
  void prune_rigid();
  void reserve_prune_buffers();
  void evaluate_rigid(bool energy);
  void enqueue_rigid_steps(int m, const Dynamics& dyn);
  void run_rigid_batch(int m, const Dynamics& dyn);
  void advance_rigid(int n_steps, const Dynamics& dyn);
  void upload_walls();
  void download_walls();
  int steps_before_wall_rebuild(double dt) const;
  void sync() { CLAYDEM_CUDA(cudaStreamSynchronize(stream_)); }
  bool fixed() const { return opt_.reduction == Reduction::Fixed; }
  // backend.law: the compiled 6/5 form where the case allows it, unless "general" was asked for.
  LawForm law_form_used() const { return opt_.general_law ? LawForm::General : law_form(setup_.law); }

  CudaOptions opt_;
  cudaStream_t stream_ = nullptr;
  unsigned long long* pinned_ = nullptr;  // small host mirror for flags and counters
  // The state as report() and download() read it: packed on the device, one copy into pinned memory, kept until
  // the state changes (fourteen pageable copies took 0.16 ms of each 20-step servo period on an H100, session 12).
  DeviceArray<unsigned char> mirror_dev_;
  unsigned char* mirror_host_ = nullptr;
  size_t mirror_host_bytes_ = 0;
  bool mirror_fresh_ = false;
  long long mirror_round_trips_ = 0, mirror_with_batch_ = 0;
  void refresh_mirror();
  void enqueue_mirror();
  const HostMirrorRow* mirror_rows() const { return reinterpret_cast<const HostMirrorRow*>(mirror_host_); }
  const HostMirrorTail& mirror_tail() const {
    return *reinterpret_cast<const HostMirrorTail*>(mirror_host_ + sizeof(HostMirrorRow) * n_);
  }
  std::string device_name_;
  BackendSetup setup_;
  std::vector<Wall> walls_;
  BoxView box_{};
  int n_ = 0, tbits_ = 0;
  std::vector<int> id_;
  int id_span_ = 1;  // one more than the largest stable id (the pair sort key's range)

  DeviceArray<Vec3> pos_, vel_, angmom_, force_, torque_, ref_pos_;
  DeviceArray<Quat> quat_, ref_quat_;
  DeviceArray<Mat3> rot_;
  DeviceArray<double> contact_, acc_, wall_now_, wall_sum_;
  DeviceArray<Vec3> t_offset_;
  DeviceArray<double> t_radius_;
  DeviceArray<unsigned char> t_kind_, active_flag_, wall_flag_;
  DeviceArray<int> active_list_, flag_, offset_base_;
  DeviceArray<int2> wall_items_;  // (wall, platelet), in wall order: wall w's are [wall_item_first_[w], [w + 1])
  std::vector<int> wall_item_first_;
  void set_wall_items(const std::vector<int2>& items);
  // The servo's platen stiffness (Backend::wall_stiffness): the wall whose stiffness each mirror pack forms (-1:
  // none), the per-item sums, and the wall the host mirror's value is of (-1: none).
  int stiffness_wall_ = -1, mirror_stiffness_wall_ = -1;
  DeviceArray<double> stiffness_items_;
  // Spheres and list.
  DeviceArray<unsigned long long> keys_, keys_sorted_, list_counters_;
  DeviceArray<int> vals_, vals_sorted_, count_, nbr_, cell_start_, cell_end_;
  // Pruned (inner) list, same layout and capacity, and the poses at the last prune (design: two-level list).
  DeviceArray<int> inner_count_, inner_nbr_;
  DeviceArray<Vec3> prune_pos_;
  DeviceArray<Quat> prune_quat_;
  bool prune_enabled_ = true, prune_due_ = true;
  long long prunes_ = 0;
  DeviceArray<unsigned> ids_;
  DeviceArray<double4_32a> spos_;
  DeviceArray<char> cub_temp_;
  int n_active_spheres_ = 0, n_active_plates_ = 0, n_wall_items_ = 0, cap_ = 32;
  long long list_entries_ = 0, cells_ = 0;
  GridView grid_{};

  std::vector<double> ref_wall_pos_;
  int wall_samples_ = 0;
  long long steps_ = 0, rebuilds_ = 0;
  unsigned long long hits_ = 0, wall_hits_ = 0;
  bool forces_valid_ = false, counters_valid_ = false;
  Vec3 last_gravity_{0, 0, 0};
  long long stat_steps_ = 0, stat_rebuilds_ = 0;
  double stat_rebuild_s_ = 0;

  // Rigid path.
  bool rigid_ = false;
  DeviceArray<double4_32a> t_off4_;
  DeviceArray<int> ids_dev_;
  // The template grids built so far, by cell size (build_template_grid): the adaptive skin moves among a few values
  // (x1.25 steps between the case's skin and its limit), and a rebuilt grid cost 0.33 ms a skin change with its
  // upload and synchronisation (H200, session 24: 3.4 s of a 60 s settle).
  struct TemplateGrid {
    DeviceArray<int> start;
    DeviceArray<unsigned short> idx;
    TemplateGridView view{};
  };
  std::vector<std::unique_ptr<TemplateGrid>> template_grids_;
  TemplateGridView tgrid_{};
  int n_pairs_ = 0, pair_cap_ = 0, n_rows_ = 0, row_cap_ = 0;
  long long entries_ = 0;
  DeviceArray<int2> pair_ij_tmp_, pair_ij_;
  DeviceArray<int4> rows_;
  DeviceArray<Vec3> pair_shift_tmp_, pair_shift_, pair_ref_t_;
  DeviceArray<unsigned long long> pair_keys_, pair_keys_sorted_, narrow_counters_;
  // backend.cuda.narrow = "stash": the count pass's rows (NarrowStash), room for stash_cap_ of them (0 until the
  // first rebuild has counted the rows; then 1.25 times the most rows a rebuild has had, plus 1024), each
  // stash_width_ partners wide (the longest row seen, with room to grow: the dense bench's rows hold at most 10 of
  // the 48 a row may have, and a stash 48 wide took 958 MB of its device memory against 535 without one).
  DeviceArray<int4> stash_row_;
  DeviceArray<unsigned short> stash_nbr_;
  DeviceArray<int2> stash_slot_;
  int stash_cap_ = 0, stash_width_ = 0;
  DeviceArray<int> pair_vals_, pair_vals_sorted_, pair_rows_;
  DeviceArray<int> chunk_rows_, chunk_offset_;  // the narrow phase's rows per (pair, chunk of i's spheres), scanned
  DeviceArray<unsigned> pair_count_;
  DeviceArray<Quat> pair_ref_q_;
  DeviceArray<RelPose> pair_pose_;
  DeviceArray<long long> pair_acc_;  // the pair sums: two buffers of n_pairs_ x kPairStride (pair_sums)
  // backend.cuda.scatter = "finish": each platelet's pairs with rows (PlatePairsView), built at each rebuild.
  DeviceArray<int> plate_pair_offset_, plate_pair_entry_;
  DeviceArray<Mat3> rot_step_;  // the step's rotations, copied by the pose blocks for the gathering finish
  std::vector<int> plate_pair_offset_host_, plate_pair_entry_host_;
  void build_plate_pairs(const std::vector<int2>& pij, const std::vector<int>& prows);
  // Buffer b (0, 1) of the pair sums; pairs_view() holds buffer 0, the only one outside a gathering batch.
  void* pair_sums(int b) const {
    return pair_acc_.get() + static_cast<size_t>(b) * std::max(pair_slots_, 1) * kPairStride;
  }
  DeviceArray<unsigned short> rnbr_, entry_b_;
  // backend.cuda.row_order = "count": the sort's keys and permutation, and the rows being gathered
  DeviceArray<unsigned long long> row_keys_, row_keys_sorted_;
  DeviceArray<int> row_order_, row_order_sorted_;
  DeviceArray<int4> rows_gathered_;
  DeviceArray<unsigned short> rnbr_gathered_;
  DeviceArray<int> row_count_, entry_offset_, entry_row_;  // backend.cuda.rows = "entries"
  long long n_entries_ = 0;
  // Pruned rows (backend.cuda.prune on the rigid path; not with rows = "entries"): the rows and partners within
  // cutoff + inner skin (inner_fraction_ x skin) at the last prune, which the step reads; valid while every pair's
  // motion bound since then stays below the inner skin (status bit 2), re-pruned ahead of that from the rows of
  // the last rebuild. Same sums in the same order as the full rows (fixed mode: bitwise the same trajectory).
  bool rigid_prune_ = false;
  double inner_fraction_ = 0.25;
  DeviceArray<Quat> pair_prune_q_;
  DeviceArray<Vec3> pair_prune_t_;
  DeviceArray<int4> inner_rows_;
  DeviceArray<unsigned short> inner_nbr_rows_;  // the pruned rows' partners, column-major (as the full rows)
  DeviceArray<uint4> inner_chunks_;  // or eight to a chunk (backend.cuda.partners = "chunks", RigidRowsView::chunk)
  DeviceArray<unsigned long long> prune_mask_, prune_counters_;
  DeviceArray<int> prune_flag_, prune_slot_, inner_live_;
  double last_prune_bound_ = 0;
  DeviceArray<RigidStatus> status_;
  DeviceArray<WallsView> walls_dev_, walls_snap_;
  DeviceArray<Vec3> snap_pos_, snap_vel_, snap_angmom_, snap_force_, snap_torque_;
  DeviceArray<Quat> snap_quat_;
  DeviceArray<double> snap_contact_, snap_wall_sum_;
  // Captured step sequences of 1, 2, 4, ..., kBatch steps (index log2 of the length). A batch of m steps is its
  // snapshot kernel and then the graphs of m's binary digits, so every batch length the host asks for (the servo's
  // 20 steps, the remainder before a platen rebuild) replays graphs; before session 11 only full 32-step batches
  // did, and the reduced runs launched nearly all their loading batches kernel by kernel (~20 us a step more than
  // settling with graphs, bench/NOTES.md v7). A graph is recaptured (exec update in place) when the lists, the
  // skin or the buffers changed since (invalidate_graphs) or the dynamics differ.
  struct StepGraph {
    cudaGraphExec_t exec = nullptr;
    long long generation = -1;
    Dynamics dyn{};
  };
  static constexpr int kStepGraphs = 6;  // 1 .. 32 steps
  StepGraph step_graphs_[kStepGraphs];
  long long graph_generation_ = 0;
  void invalidate_graphs() { ++graph_generation_; }
  // The rigid path's template-pair kernel the options chose (rows, prefetching rows, or entries).
  void launch_rows(const RigidPairsView& rp, const PlateletsView& pv, const TemplateView& tv, const AccView& av,
                   bool energy, bool overlap, const RowWalls& walls = {}, const RowPoses& poses = {}) {
    if (opt_.rows_entries)
      launch_rigid_entries(rows_view(), rp, pv, tv, setup_.law, av, fixed(), energy, law_form_used(), stream_);
    else
      launch_rigid_rows(rigid_prune_ ? inner_rows_view() : rows_view(), rp, pv, tv, setup_.law, av, fixed(), energy,
                        law_form_used(), opt_.rows_prefetch, stream_, overlap, walls, poses);
  }
  // The fused step's wall items go to the rows kernel (backend.cuda.walls = "rows"), except beside the entries
  // kernel, which has no wall blocks.
  bool walls_in_rows() const { return opt_.walls_in_rows && opt_.fused_step && !opt_.rows_entries; }
  // backend.cuda.poses: only with the walls in the rows kernel (whose walls instance has the pose blocks); auto by
  // the rows grid, which changes only at a rebuild (n_rows_), and a rebuild zeroes the pair sums that the two forms
  // leave differently (the pose kernel clears them before the rows, the rows form's scatter after reading them).
  bool poses_in_rows() const {
    if (!walls_in_rows() || opt_.poses == CudaOptions::PosePlace::Kernel) return false;
    return opt_.poses == CudaOptions::PosePlace::Rows || rows_waves() <= opt_.poses_rows_waves;
  }
  // The fused step's kernels after a batch's first are programmatic dependents of the one before (overlap). Not
  // with the entries kernel, which has no device-side wait.
  bool overlap_step() const { return opt_.overlap && opt_.fused_step && !opt_.rows_entries; }
  // Waves of resident blocks the rows kernel's grid is (256 threads; 4 blocks per SM, 2 prefetching).
  double rows_waves() const {
    const double grid = (static_cast<double>(rigid_prune_ ? std::max(inner_slots_, 1) : n_rows_) + 255) / 256;
    return grid / (static_cast<double>(sm_count_) * (opt_.rows_prefetch ? 2 : 4));
  }
  int sm_count_ = 1;
  void launch_step_graph(int log2_steps, const Dynamics& dyn);
  double last_pair_bound_ = 0, last_centre_bound_ = 0;
  // The rigid path's skin adapts to the motion (adapt_rigid_skin): the lists of a larger skin hold more
  // far-apart template pairs, which the rows kernel skips without a contribution, so the forces and the
  // trajectory do not depend on it (fixed mode: bitwise); only the cost does.
  double rigid_skin_ = 0, max_rigid_skin_ = 1e300;
  double batches_at_rebuild_ = 0, last_rebuild_s_ = 0, last_list_cost_ = 0;  // adapt_rigid_skin's cost measure
  int skin_direction_ = 1;
  long long steps_since_rebuild_ = 0;
  void adapt_rigid_skin();
  void set_rigid_skin(double s);
  double rigid_skin_limit() const;
  double skin() const { return rigid_ ? rigid_skin_ : setup_.neighbours.skin; }
  // The platelet-pair list's and the wall items' skin (CudaOptions::pair_skin_factor; the rows keep skin()): the
  // list lasts while every centre has moved less than half of it, within the periodic key's reach.
  double pair_skin() const {
    if (!rigid_) return setup_.neighbours.skin;
    return std::max(rigid_skin_, std::min(opt_.pair_skin_factor * rigid_skin_, max_rigid_skin_));
  }
  long long replays_ = 0, batches_ = 0;
  static constexpr int kRebuildStages = 5;  // (Ledger::rebuild_gpu)
  // Host wall-time ledger (time_ledger()): seconds and counts per category since creation.
  struct Ledger {
    double advance = 0, batches = 0, replay = 0, rebuild = 0, capture = 0, report = 0, transfer = 0, scale = 0,
           prune = 0, skin_change = 0;
    double batches_gpu = 0;  // the batches' device time, from events around them (the rest is the host's share)
    long long graph_launches = 0, captures = 0, updates_failed = 0, rebuilds = 0,
              advance_calls = 0, reports = 0, transfers = 0, scales = 0, lookahead_rebuilds = 0,
              wall_rebuilds = 0, replay_rebuilds = 0, skin_changes = 0, prunes = 0, lookahead_prunes = 0,
              replay_prunes = 0, lookahead_by_centres = 0, narrow_placed = 0, narrow_searched = 0,
              graph_key_changes = 0;  // rebuilds whose graphs had to be captured again (refresh_graphs_after_rebuild)
    long long batched_steps = 0, steps_poses_in_rows = 0;  // backend.cuda.poses: which form the batches ran
    // The rigid rebuild's host time by its synchronisations: the wall flags and platelet pairs up to the pair
    // count, then the pairs' sort and the narrow phase's counts, then the fill, row order, wall items and prune.
    double rebuild_pairs = 0, rebuild_counts = 0, rebuild_rest = 0;
    // Its device time by stage (events): wall flags and pairs, sort and narrow counts, narrow fill, row order,
    // the rest (entries, prune, uploads).
    double rebuild_gpu[kRebuildStages] = {};
  } ledger_;
  cudaEvent_t batch_start_ = nullptr, batch_end_ = nullptr;  // around each batch's kernels (Ledger::batches_gpu)
  // The rigid rebuild's device time by stage (Ledger::rebuild_gpu): a start and an end event around each stage's
  // launches, read after the rebuild's last synchronisation (no synchronisation of their own).
  cudaEvent_t rebuild_events_[2 * kRebuildStages] = {};
  void mark_rebuild(int stage, bool end) {
    CLAYDEM_CUDA(cudaEventRecord(rebuild_events_[2 * stage + end], stream_));
  }
  bool status_nonfinite_ = false, status_range_ = false;
};

constexpr int kBatch = 32;  // steps per CUDA graph launch (one host synchronisation each)

WallsView CudaBackend::walls_view() const {
  WallsView w{};
  w.n = static_cast<int>(walls_.size());
  for (int i = 0; i < w.n; ++i) {
    w.type[i] = static_cast<int>(walls_[i].type);
    w.point[i] = walls_[i].point;
    w.normal[i] = walls_[i].normal;
    w.radius[i] = walls_[i].radius;
    w.speed[i] = walls_[i].speed;
  }
  return w;
}

// The device copy of the walls: the wall kernel reads it; the rigid path also moves the platens there.
void CudaBackend::upload_walls() {
  const WallsView w = walls_view();
  walls_dev_.reserve(1);
  // From pageable memory: staged before the call returns, so the local may go.
  CLAYDEM_CUDA(cudaMemcpyAsync(walls_dev_.get(), &w, sizeof(WallsView), cudaMemcpyHostToDevice, stream_));
}

void CudaBackend::download_walls() {
  WallsView w;
  CLAYDEM_CUDA(cudaMemcpyAsync(&w, walls_dev_.get(), sizeof(WallsView), cudaMemcpyDeviceToHost, stream_));
  sync();
  for (size_t i = 0; i < walls_.size(); ++i) walls_[i].point = w.point[i];
}

void CudaBackend::initialize(const BackendSetup& setup, const PlateletState& state) {
  setup_ = setup;
  walls_ = setup.walls;
  if (walls_.size() > static_cast<size_t>(kMaxWalls))
    throw std::invalid_argument("cuda backend: at most " + std::to_string(kMaxWalls) + " walls");
  const PlateletTemplate& t = setup.tmpl;
  tbits_ = 1;
  while ((1 << tbits_) < t.count()) ++tbits_;
  const Vec3 L = setup.box.length();
  const double len[3] = {L.x, L.y, L.z};
  box_.any = setup.box.any_periodic();
  for (int a = 0; a < 3; ++a) {
    box_.periodic[a] = setup.box.periodic[a];
    box_.len[a] = len[a];
    box_.inv_len[a] = len[a] > 0 ? 1.0 / len[a] : 0.0;
  }
  t_offset_.upload(t.offset.data(), t.offset.size(), stream_);  // every variant
  {
    std::vector<double4_32a> o4(t.offset.size());
    for (size_t k = 0; k < o4.size(); ++k) {
      const int i = static_cast<int>(k % t.count());
      const double r = t.kind[i] == kEdge ? -t.radius[i] : t.radius[i];
      o4[k] = make_double4_32a(t.offset[k].x, t.offset[k].y, t.offset[k].z, r);
    }
    t_off4_.upload(o4.data(), o4.size(), stream_);
    sync();
  }
  // The rigid path needs double precision and template indices that fit 16 bits; otherwise the sphere path runs.
  // (Periodic images: at most 15 periods of reach per axis, ids below 2^24, for the pair sort key.)
  {
    const double plate_reach = 2 * t.bounding_radius + setup.law.shape.cutoff + setup.neighbours.skin;
    bool ok = opt_.rigid && opt_.precision == Precision::Double && t.count() < 65536;
    for (int a = 0; a < 3; ++a)
      if (box_.periodic[a] && plate_reach > 14 * box_.len[a]) ok = false;
    for (int id : state.id)
      if (id < 0 || id >= (1 << 24)) ok = false;
    rigid_ = ok;
  }
  rigid_prune_ = rigid_ && opt_.prune && !opt_.rows_entries && opt_.rigid_inner_fraction > 0;
  inner_fraction_ = opt_.rigid_inner_fraction;
  rigid_skin_ = setup.neighbours.skin;
  // The pair sort key holds 5 bits of periodic image per axis: the adapted skin keeps the reach within 14 periods.
  max_rigid_skin_ = 1e300;
  for (int a = 0; a < 3; ++a)
    if (box_.periodic[a])
      max_rigid_skin_ = std::min(max_rigid_skin_, 14 * box_.len[a] - 2 * t.bounding_radius - setup.law.shape.cutoff);
  template_grids_.clear();  // (a new template)
  if (rigid_) build_template_grid();
  status_.reserve(1);
  CLAYDEM_CUDA(cudaMemsetAsync(status_.get(), 0, sizeof(RigidStatus), stream_));
  upload_walls();
  t_radius_.upload(t.radius.data(), t.count(), stream_);
  t_kind_.upload(t.kind.data(), t.count(), stream_);
  steps_ = rebuilds_ = 0;
  upload(state);
}

void CudaBackend::upload(const PlateletState& s) {
  mirror_fresh_ = false;
  n_ = s.count();
  if (n_ > 0 && static_cast<long long>(n_ - 1) >= (1LL << (32 - tbits_)))
    throw std::invalid_argument("cuda backend: too many platelets for the packed sphere id");
  id_ = s.id;
  std::vector<int> base(n_);
  for (int p = 0; p < n_; ++p) base[p] = template_variant(id_[p], setup_.tmpl.variants) * setup_.tmpl.count();
  offset_base_.upload(base.data(), n_, stream_);
  ids_dev_.upload(id_.data(), n_, stream_);
  id_span_ = 1;
  for (int id : id_) id_span_ = std::max(id_span_, id + 1);
  if (rigid_) {
    snap_pos_.reserve(n_); snap_vel_.reserve(n_); snap_angmom_.reserve(n_); snap_force_.reserve(n_);
    snap_torque_.reserve(n_); snap_quat_.reserve(n_); snap_contact_.reserve(n_);
    walls_snap_.reserve(1);
    snap_wall_sum_.reserve(kMaxWalls * kWallStride);
    invalidate_graphs();  // buffers may have moved
  }
  pos_.upload(s.pos.data(), n_, stream_);
  vel_.upload(s.vel.data(), n_, stream_);
  angmom_.upload(s.angmom.data(), n_, stream_);
  quat_.upload(s.quat.data(), n_, stream_);
  force_.reserve(n_); torque_.reserve(n_); ref_pos_.reserve(n_); ref_quat_.reserve(n_); rot_.reserve(n_);
  prune_pos_.reserve(n_); prune_quat_.reserve(n_);
  contact_.reserve(n_);
  acc_.reserve(acc_words());
  wall_now_.reserve(kMaxWalls * kWallStride);
  wall_sum_.reserve(kMaxWalls * kWallStride);
  CLAYDEM_CUDA(cudaMemsetAsync(wall_now_.get(), 0, sizeof(double) * kMaxWalls * kWallStride, stream_));
  CLAYDEM_CUDA(cudaMemsetAsync(wall_sum_.get(), 0, sizeof(double) * kMaxWalls * kWallStride, stream_));
  flag_.reserve(1);
  CLAYDEM_CUDA(cudaMemsetAsync(flag_.get(), 0, sizeof(int), stream_));
  wall_samples_ = 0;
  launch_rotations(plate_view(), stream_);
  rebuild();
  forces_valid_ = false;
}

void CudaBackend::set_wall_items(const std::vector<int2>& items) {
  n_wall_items_ = static_cast<int>(items.size());
  if (n_wall_items_ > item_slots_) item_slots_ = n_wall_items_ + n_wall_items_ / 16 + 16;  // (grow-only)
  wall_items_.reserve(static_cast<size_t>(std::max(item_slots_, 1)));
  wall_items_.upload(items.data(), items.size(), stream_);
  wall_item_first_.assign(walls_.size() + 1, 0);
  for (const int2& it : items) ++wall_item_first_[it.x + 1];
  for (size_t w = 0; w < walls_.size(); ++w) wall_item_first_[w + 1] += wall_item_first_[w];
}

double CudaBackend::wall_stiffness(int w) {
  if (w < 0 || w != stiffness_wall_) return std::numeric_limits<double>::quiet_NaN();
  refresh_mirror();
  if (mirror_stiffness_wall_ != w) {  // a mirror packed before the wall was named
    mirror_fresh_ = false;
    refresh_mirror();
  }
  return mirror_tail().wall_stiffness;
}

void CudaBackend::refresh_mirror() {
  if (!forces_valid_) compute_forces();
  if (mirror_fresh_) return;
  enqueue_mirror();
  sync();
  ++mirror_round_trips_;
  mirror_fresh_ = true;
}

// The pack kernel and the copy to the host mirror, on the stream (the caller synchronises).
void CudaBackend::enqueue_mirror() {
  const size_t bytes = sizeof(HostMirrorRow) * n_ + sizeof(HostMirrorTail);
  mirror_dev_.reserve(bytes);
  if (mirror_host_bytes_ < bytes) {
    if (mirror_host_) CLAYDEM_CUDA(cudaFreeHost(mirror_host_));
    mirror_host_ = nullptr;
    mirror_host_bytes_ = 0;
    CLAYDEM_CUDA(cudaMallocHost(reinterpret_cast<void**>(&mirror_host_), bytes));
    mirror_host_bytes_ = bytes;
  }
  unsigned char* dev = mirror_dev_.get();
  // The servo's platen stiffness from the same state (its per-item sums, added in item order by the pack kernel).
  const double* stiffness = nullptr;
  int n_stiffness = 0;
  mirror_stiffness_wall_ = -1;
  const int w = stiffness_wall_;
  if (w >= 0 && w + 1 < static_cast<int>(wall_item_first_.size())) {
    n_stiffness = wall_item_first_[w + 1] - wall_item_first_[w];
    stiffness_items_.reserve(std::max(n_stiffness, 1));
    launch_wall_stiffness(wall_items_.get(), wall_item_first_[w], n_stiffness, plate_view(), tmpl_view(),
                          walls_dev_.get(), setup_.law, stiffness_items_.get(), stream_);
    stiffness = stiffness_items_.get();
    mirror_stiffness_wall_ = w;
  }
  launch_pack_mirror(plate_view(), wall_now_.get(), wall_sum_.get(), acc_view().counters, status_.get(),
                     reinterpret_cast<HostMirrorRow*>(dev),
                     reinterpret_cast<HostMirrorTail*>(dev + sizeof(HostMirrorRow) * n_), stiffness, n_stiffness,
                     stream_);
  CLAYDEM_CUDA(cudaMemcpyAsync(mirror_host_, dev, bytes, cudaMemcpyDeviceToHost, stream_));
}

void CudaBackend::download(PlateletState& s) {
  ScopeTimer timer(ledger_.transfer);
  ++ledger_.transfers;
  refresh_mirror();
  s.resize(n_);
  s.id = id_;
  const HostMirrorRow* m = mirror_rows();
  for (int p = 0; p < n_; ++p) {
    s.pos[p] = m[p].pos;
    s.vel[p] = m[p].vel;
    s.angmom[p] = m[p].angmom;
    s.quat[p] = m[p].quat;
    s.force[p] = m[p].force;
    s.torque[p] = m[p].torque;
  }
}

void CudaBackend::set_walls(const std::vector<Wall>& walls) {
  if (walls.size() != walls_.size()) throw std::invalid_argument("set_walls: the number of walls changed");
  mirror_fresh_ = false;
  const bool moved = !same_wall_geometry(walls, walls_);
  walls_ = walls;
  upload_walls();
  if (moved) forces_valid_ = false;  // a speed alone (the servo's every period) changes no force
}

bool CudaBackend::walls_need_rebuild() const {
  const double half_skin = 0.5 * pair_skin();
  for (size_t w = 0; w < walls_.size(); ++w)
    if (walls_[w].type == WallType::Plane &&
        std::fabs(dot(walls_[w].point, walls_[w].normal) - ref_wall_pos_[w]) > half_skin)
      return true;
  return false;
}

// Both paths: the reference poses and wall positions the displacement bounds are measured from.
void CudaBackend::rebuild() {
  const auto t0 = Clock::now();
  struct RecordDuration {  // the rebuild's own duration, for adapt_rigid_skin
    double& out;
    Clock::time_point t0 = Clock::now();
    ~RecordDuration() { out = std::chrono::duration<double>(Clock::now() - t0).count(); }
  } record{last_rebuild_s_};
  batches_at_rebuild_ = ledger_.batches;
  ScopeTimer timer(ledger_.rebuild);
  ++ledger_.rebuilds;
  steps_since_rebuild_ = 0;
  ++rebuilds_;
  ++stat_rebuilds_;
  const size_t nW = walls_.size();
  ref_wall_pos_.resize(nW);
  for (size_t w = 0; w < nW; ++w) ref_wall_pos_[w] = dot(walls_[w].point, walls_[w].normal);
  if (n_ > 0) {
    CLAYDEM_CUDA(cudaMemcpyAsync(ref_pos_.get(), pos_.get(), sizeof(Vec3) * n_, cudaMemcpyDeviceToDevice, stream_));
    CLAYDEM_CUDA(cudaMemcpyAsync(ref_quat_.get(), quat_.get(), sizeof(Quat) * n_, cudaMemcpyDeviceToDevice, stream_));
  }
  if (rigid_) {
    rebuild_rigid();
    stat_rebuild_s_ += std::chrono::duration<double>(Clock::now() - t0).count();
    return;
  }
  const PlateletTemplate& t = setup_.tmpl;
  const double skin = setup_.neighbours.skin, cut = setup_.law.shape.cutoff;

  // Broad phase on the device; the flags (a few KB) come back to build the active list and wall items.
  active_flag_.reserve(std::max(n_, 1));
  wall_flag_.reserve(std::max<size_t>(nW * n_, 1));
  launch_broad_phase(plate_view(), box_, walls_view(), 2 * t.bounding_radius + cut + skin,
                     t.bounding_radius + cut + skin, active_flag_.get(), wall_flag_.get(), stream_);
  std::vector<unsigned char> aflag(n_), wflag(nW * n_);
  std::vector<Vec3> pos(n_);
  active_flag_.download(aflag.data(), n_, stream_);
  wall_flag_.download(wflag.data(), nW * n_, stream_);
  pos_.download(pos.data(), n_, stream_);
  sync();
  std::vector<int> active;
  std::vector<int2> items;
  for (int p = 0; p < n_; ++p)
    if (aflag[p]) active.push_back(p);
  for (size_t w = 0; w < nW; ++w)
    for (int p = 0; p < n_; ++p)
      if (wflag[w * n_ + p]) items.push_back(make_int2(static_cast<int>(w), p));
  n_active_plates_ = static_cast<int>(active.size());
  active_list_.upload(active.data(), active.size(), stream_);
  set_wall_items(items);
  const long long nA = static_cast<long long>(active.size()) * t.count();
  if (nA > 2000000000LL) throw std::invalid_argument("cuda backend: more than 2e9 active spheres");
  n_active_spheres_ = static_cast<int>(nA);

  // Grid: cells of the sphere reach; periodic axes tile the period, others span the active platelets.
  const double reach = 2 * t.max_radius + cut + skin;
  GridView g{};
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  for (int p : active) {
    const double x[3] = {pos[p].x, pos[p].y, pos[p].z};
    for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], x[a]), hi[a] = std::max(hi[a], x[a]);
  }
  const double blo[3] = {setup_.box.lo.x, setup_.box.lo.y, setup_.box.lo.z};
  double cell = reach;
  for (int attempt = 0;; ++attempt) {
    long long total = 1;
    for (int a = 0; a < 3; ++a) {
      g.periodic[a] = box_.periodic[a];
      if (g.periodic[a]) {
        g.ncell[a] = std::max(1, static_cast<int>(std::floor(box_.len[a] / cell)));
        g.cell[a] = box_.len[a] / g.ncell[a];
        g.origin[a] = blo[a];
      } else {
        const double l = active.empty() ? 0.0 : lo[a] - t.bounding_radius - reach;
        const double h = active.empty() ? 0.0 : hi[a] + t.bounding_radius + reach;
        g.cell[a] = cell;
        g.origin[a] = l;
        g.ncell[a] = std::max(1, static_cast<int>(std::floor((h - l) / cell)) + 1);
      }
      total *= g.ncell[a];
    }
    // Keep the dense cell table within ~256 MB and the coordinates within 21 bits: coarser cells only cost
    // more distance checks.
    if ((total <= (1LL << 25) && std::max({g.ncell[0], g.ncell[1], g.ncell[2]}) < (1 << 21)) || attempt > 40) {
      cells_ = total;
      break;
    }
    cell *= 1.25;
  }
  int maxn = std::max({g.ncell[0], g.ncell[1], g.ncell[2]}), bits = 1;
  while ((1 << bits) < maxn) ++bits;

  keys_.reserve(nA); keys_sorted_.reserve(nA); vals_.reserve(nA); vals_sorted_.reserve(nA);
  ids_.reserve(nA); spos_.reserve(nA); count_.reserve(nA);
  cell_start_.reserve(cells_); cell_end_.reserve(cells_);
  const PlateletsView pv = plate_view();
  const TemplateView tv = tmpl_view();
  launch_sphere_keys(pv, tv, active_list_.get(), n_active_spheres_, g, keys_.get(), vals_.get(), stream_);
  size_t temp = 0;
  CLAYDEM_CUDA(gpu::sort_pairs(nullptr, temp, keys_.get(), keys_sorted_.get(), vals_.get(),
                                               vals_sorted_.get(), n_active_spheres_, 0, 3 * bits, stream_));
  cub_temp_.reserve(std::max<size_t>(temp, 1));
  temp = cub_temp_.capacity();
  if (n_active_spheres_ > 0)
    CLAYDEM_CUDA(gpu::sort_pairs(cub_temp_.get(), temp, keys_.get(), keys_sorted_.get(), vals_.get(),
                                                 vals_sorted_.get(), n_active_spheres_, 0, 3 * bits, stream_));
  launch_gather_ids(vals_sorted_.get(), active_list_.get(), n_active_spheres_, tv, ids_.get(), stream_);
  launch_sphere_positions(sphere_view(), pv, tv, stream_);
  CLAYDEM_CUDA(cudaMemsetAsync(cell_start_.get(), 0xff, sizeof(int) * cells_, stream_));
  launch_cell_ranges(keys_sorted_.get(), n_active_spheres_, g, cell_start_.get(), cell_end_.get(), stream_);
  g.start = cell_start_.get();
  g.end = cell_end_.get();
  grid_ = g;
  list_counters_.reserve(3);  // [0] longest row, [1] outer entries, [2] inner entries (prune)
  for (int pass = 0; pass < 2; ++pass) {
    nbr_.reserve(static_cast<size_t>(cap_) * nA);
    CLAYDEM_CUDA(cudaMemsetAsync(list_counters_.get(), 0, 2 * sizeof(unsigned long long), stream_));
    launch_build_list(sphere_view(), keys_sorted_.get(), g, box_, tv, cut + skin, count_.get(), nbr_.get(), cap_,
                      list_counters_.get(), stream_);
    list_counters_.download(pinned_, 2, stream_);
    sync();
    const int maxc = static_cast<int>(pinned_[0]);
    list_entries_ = static_cast<long long>(pinned_[1]);
    if (maxc <= cap_) break;
    cap_ = maxc + 4;  // the second pass fits by construction
  }
  prune_due_ = true;  // the next evaluation prunes the new list at its positions
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  stat_rebuild_s_ += s;
}

void CudaBackend::prune() {
  ++prunes_;
  prune_due_ = false;
  const long long nA = n_active_spheres_;
  inner_count_.reserve(std::max<long long>(nA, 1));
  inner_nbr_.reserve(std::max<size_t>(static_cast<size_t>(cap_) * nA, 1));
  if (n_ > 0) {
    CLAYDEM_CUDA(cudaMemcpyAsync(prune_pos_.get(), pos_.get(), sizeof(Vec3) * n_, cudaMemcpyDeviceToDevice, stream_));
    CLAYDEM_CUDA(cudaMemcpyAsync(prune_quat_.get(), quat_.get(), sizeof(Quat) * n_, cudaMemcpyDeviceToDevice, stream_));
  }
  unsigned long long* counter = list_counters_.get() + 2;
  CLAYDEM_CUDA(cudaMemsetAsync(counter, 0, sizeof(unsigned long long), stream_));
  launch_prune_list(sphere_view(), box_, setup_.law.shape.cutoff + kInnerSkinFraction * setup_.neighbours.skin,
                    inner_count_.get(), inner_nbr_.get(), counter, stream_);
  // Read by stats() after the next synchronisation; no wait here.
  CLAYDEM_CUDA(cudaMemcpyAsync(&pinned_[32], counter, sizeof(unsigned long long), cudaMemcpyDeviceToHost, stream_));
}

void CudaBackend::evaluate(bool energy) {
  if (rigid_) {
    evaluate_rigid(energy);
    return;
  }
  if (walls_need_rebuild()) rebuild();
  if (!walls_.empty()) upload_walls();  // the host moved them (initialize() uploaded the empty set)
  CLAYDEM_CUDA(cudaMemsetAsync(acc_.get(), 0, sizeof(double) * acc_words(), stream_));
  const PlateletsView pv = plate_view();
  const TemplateView tv = tmpl_view();
  const AccView av = acc_view();
  launch_sphere_positions(sphere_view(), pv, tv, stream_);
  if (prune_enabled_ && prune_due_) prune();
  launch_pair_forces(force_view(), pv, tv, box_, setup_.law, law_form_used(), av, opt_.precision == Precision::Mixed, fixed(),
                     energy, stream_);
  launch_wall_forces(wall_items_.get(), n_wall_items_, pv, tv, walls_dev_.get(), setup_.law, av, fixed(), energy,
                     stream_);
  counters_valid_ = false;
}

// --- rigid path ------------------------------------------------------------------------------------------

// Per template variant, the sphere indices grouped by in-plane cell (body frame), cells of the largest
// sphere-pair reach (2 r_max + cutoff + skin) so that the narrow phase looks at 3 x 3 cells; built once per cell size.
void CudaBackend::build_template_grid() {
  const PlateletTemplate& t = setup_.tmpl;
  const int n = t.count(), nv = t.variants;
  const double cell = 2 * t.max_radius + setup_.law.shape.cutoff + skin();
  for (const auto& grid : template_grids_)
    if (grid->view.cell == cell) {
      tgrid_ = grid->view;
      return;
    }
  if (template_grids_.size() >= 32) {  // a bound: x1.25 then /1.25 need not give back the same double
    sync();
    template_grids_.clear();
  }
  double lo[2] = {1e300, 1e300}, hi[2] = {-1e300, -1e300}, zc = 0;
  for (const Vec3& o : t.offset) {
    lo[0] = std::min(lo[0], o.x); hi[0] = std::max(hi[0], o.x);
    lo[1] = std::min(lo[1], o.y); hi[1] = std::max(hi[1], o.y);
    zc = std::max(zc, std::fabs(o.z));
  }
  TemplateGridView g{};
  g.origin[0] = lo[0];
  g.origin[1] = lo[1];
  g.cell = cell;
  g.nx = static_cast<int>(std::floor((hi[0] - lo[0]) / cell)) + 1;
  g.ny = static_cast<int>(std::floor((hi[1] - lo[1]) / cell)) + 1;
  g.zc = zc;
  const int nc = g.nx * g.ny;
  std::vector<int> start(static_cast<size_t>(nv) * (nc + 1));
  std::vector<unsigned short> idx(static_cast<size_t>(nv) * n);
  for (int v = 0; v < nv; ++v) {
    const Vec3* off = t.offsets(v);
    std::vector<int> cell_of(n), count(nc + 1, 0);
    for (int i = 0; i < n; ++i) {
      const int cx = std::min(g.nx - 1, std::max(0, static_cast<int>(std::floor((off[i].x - lo[0]) / cell))));
      const int cy = std::min(g.ny - 1, std::max(0, static_cast<int>(std::floor((off[i].y - lo[1]) / cell))));
      cell_of[i] = cy * g.nx + cx;
      ++count[cell_of[i] + 1];
    }
    for (int c = 0; c < nc; ++c) count[c + 1] += count[c];
    int* st = &start[static_cast<size_t>(v) * (nc + 1)];
    for (int c = 0; c <= nc; ++c) st[c] = count[c];
    std::vector<int> fill(count.begin(), count.end() - 1);
    for (int i = 0; i < n; ++i) idx[static_cast<size_t>(v) * n + fill[cell_of[i]]++] = static_cast<unsigned short>(i);
  }
  auto grid = std::make_unique<TemplateGrid>();
  grid->start.upload(start.data(), start.size(), stream_);
  grid->idx.upload(idx.data(), idx.size(), stream_);
  sync();
  g.start = grid->start.get();
  g.idx = grid->idx.get();
  grid->view = g;
  tgrid_ = g;
  template_grids_.push_back(std::move(grid));
}

// Called by rebuild() after it has set the reference poses.
void CudaBackend::rebuild_rigid() {
  auto phase_start = Clock::now();
  auto phase_end = [&](double& into) {
    const auto now = Clock::now();
    into += std::chrono::duration<double>(now - phase_start).count();
    phase_start = now;
  };
  const PlateletTemplate& t = setup_.tmpl;
  const double skin = rigid_skin_, cut = setup_.law.shape.cutoff, pskin = pair_skin();
  const size_t nW = walls_.size();
  const PlateletsView pv = plate_view();
  const TemplateView tv = tmpl_view();

  // Wall items (the sphere path's broad phase kernel; its platelet flags are not used here), at the pair skin: valid
  // while the centres move less than half of it and the platens the other half (steps_before_wall_rebuild).
  active_flag_.reserve(std::max(n_, 1));
  wall_flag_.reserve(std::max<size_t>(nW * n_, 1));
  mark_rebuild(0, false);
  launch_broad_phase(pv, box_, walls_view(), 2 * t.bounding_radius + cut + pskin, t.bounding_radius + cut + pskin,
                     active_flag_.get(), wall_flag_.get(), stream_);
  std::vector<unsigned char> wflag(nW * n_);
  wall_flag_.download(wflag.data(), nW * n_, stream_);

  // Platelet pairs within bounding reach at the pair skin, sorted by stable ids (those farther than the rows' reach get
  // no rows; their motion bounds keep them so).
  const double plate_reach = 2 * t.bounding_radius + cut + pskin;
  pair_count_.reserve(1);
  for (int pass = 0; pass < 2; ++pass) {
    const int cap = std::max(pair_cap_, 64);
    pair_ij_tmp_.reserve(cap); pair_shift_tmp_.reserve(cap); pair_keys_.reserve(cap); pair_vals_.reserve(cap);
    CLAYDEM_CUDA(cudaMemsetAsync(pair_count_.get(), 0, sizeof(unsigned), stream_));
    launch_broad_pairs(pv, ids_dev_.get(), id_span_, box_, plate_reach, cap, pair_ij_tmp_.get(), pair_shift_tmp_.get(),
                       pair_keys_.get(), pair_vals_.get(), pair_count_.get(), stream_);
    unsigned count = 0;
    CLAYDEM_CUDA(cudaMemcpyAsync(&pinned_[56], pair_count_.get(), sizeof(unsigned), cudaMemcpyDeviceToHost, stream_));
    sync();
    std::memcpy(&count, &pinned_[56], sizeof(unsigned));
    n_pairs_ = static_cast<int>(count);
    if (n_pairs_ <= cap) break;
    pair_cap_ = n_pairs_ + n_pairs_ / 4 + 64;
  }
  mark_rebuild(0, true);
  phase_end(ledger_.rebuild_pairs);
  pair_cap_ = std::max(pair_cap_, n_pairs_);
  const int nP = n_pairs_;
  if (nP > pair_slots_) pair_slots_ = nP + nP / 16 + 64;  // (grow-only: the step's launches follow the slots)
  const int slots = pair_slots_;
  pair_keys_sorted_.reserve(std::max(nP, 1)); pair_vals_sorted_.reserve(std::max(nP, 1));
  pair_ij_.reserve(slots); pair_shift_.reserve(slots);
  pair_ref_q_.reserve(slots); pair_ref_t_.reserve(slots); pair_pose_.reserve(slots);
  pair_acc_.reserve(2 * static_cast<size_t>(slots) * kPairStride);
  // Zero, both buffers: with the poses in the rows kernel no pose kernel clears them, only the scatter after reading
  // them, or (scatter in the finish) the step after.
  CLAYDEM_CUDA(cudaMemsetAsync(pair_acc_.get(), 0, 2 * sizeof(long long) * static_cast<size_t>(slots) * kPairStride,
                               stream_));
  const int n_chunks = narrow_chunks(tmpl_view());
  const long long n_pc = static_cast<long long>(nP) * n_chunks;
  pair_rows_.reserve(std::max(nP, 1));
  chunk_rows_.reserve(static_cast<size_t>(std::max<long long>(n_pc, 1)));
  chunk_offset_.reserve(static_cast<size_t>(std::max<long long>(n_pc, 1)));
  mark_rebuild(1, false);
  if (nP > 0) {
    size_t temp = 0;
    CLAYDEM_CUDA(gpu::sort_pairs(nullptr, temp, pair_keys_.get(), pair_keys_sorted_.get(),
                                                 pair_vals_.get(), pair_vals_sorted_.get(), nP, 0, pair_key_bits(id_span_), stream_));
    cub_temp_.reserve(std::max<size_t>(temp, 1));
    temp = cub_temp_.capacity();
    CLAYDEM_CUDA(gpu::sort_pairs(cub_temp_.get(), temp, pair_keys_.get(), pair_keys_sorted_.get(),
                                                 pair_vals_.get(), pair_vals_sorted_.get(), nP, 0, pair_key_bits(id_span_), stream_));
    launch_gather_pairs(pair_vals_sorted_.get(), nP, pair_ij_tmp_.get(), pair_shift_tmp_.get(), pair_ij_.get(),
                        pair_shift_.get(), stream_);
  }

  // Narrow phase: count (and stash), scan, fill (or place the stashed rows).
  narrow_counters_.reserve(kNarrowCounters);
  CLAYDEM_CUDA(cudaMemsetAsync(narrow_counters_.get(), 0, kNarrowCounters * sizeof(unsigned long long), stream_));
  const double reach_extra = cut + skin;
  CLAYDEM_CUDA(cudaMemsetAsync(pair_rows_.get(), 0, sizeof(int) * std::max(nP, 1), stream_));
  NarrowStash stash;
  if (opt_.narrow_stash && stash_cap_ > 0)
    stash = NarrowStash{stash_cap_, stash_width_, stash_row_.get(), stash_nbr_.get(), stash_slot_.get()};
  launch_narrow(false, pairs_view(), pv, tv, tgrid_, reach_extra, pair_rows_.get(), chunk_rows_.get(), nullptr,
                rows_view(), narrow_counters_.get(), stream_, stash);
  if (n_pc > 0) {
    const int n = static_cast<int>(n_pc);
    size_t temp = 0;
    CLAYDEM_CUDA(gpu::exclusive_sum(nullptr, temp, chunk_rows_.get(), chunk_offset_.get(), n, stream_));
    cub_temp_.reserve(std::max<size_t>(temp, 1));
    temp = cub_temp_.capacity();
    CLAYDEM_CUDA(gpu::exclusive_sum(cub_temp_.get(), temp, chunk_rows_.get(), chunk_offset_.get(), n, stream_));
  }
  mark_rebuild(1, true);
  std::vector<int> prows(nP);
  std::vector<int2> pij(nP);
  int last_chunk[2] = {0, 0};  // the last chunk's offset and rows: their sum is the row count
  pair_rows_.download(prows.data(), nP, stream_);
  pair_ij_.download(pij.data(), nP, stream_);
  if (n_pc > 0) {
    CLAYDEM_CUDA(cudaMemcpyAsync(&last_chunk[0], chunk_offset_.get() + (n_pc - 1), sizeof(int), cudaMemcpyDeviceToHost,
                                 stream_));
    CLAYDEM_CUDA(cudaMemcpyAsync(&last_chunk[1], chunk_rows_.get() + (n_pc - 1), sizeof(int), cudaMemcpyDeviceToHost,
                                 stream_));
  }
  narrow_counters_.download(&pinned_[48], kNarrowCounters, stream_);  // (pinned_[48 .. 52])
  sync();
  phase_end(ledger_.rebuild_counts);
  if (pinned_[50] > 0 && rigid_skin_ > setup_.neighbours.skin) {  // an adapted skin too large for the packing
    rigid_skin_ = setup_.neighbours.skin;
    build_template_grid();
    rebuild_rigid();
    return;
  }
  if (pinned_[50] > 0)
    throw std::runtime_error("cuda backend (rigid path): a sphere has more than 48 partners within cutoff + skin, so "
                             "two platelets overlap: the run has diverged (time step too large, or a speed option); "
                             "the last checkpoint is the state to go back to");
  row_cap_ = static_cast<int>(pinned_[48]);
  entries_ = static_cast<long long>(pinned_[49]);
  n_rows_ = n_pc > 0 ? last_chunk[0] + last_chunk[1] : 0;
  rows_.reserve(std::max(n_rows_, 1));
  rnbr_.reserve(static_cast<size_t>(std::max(row_cap_, 1)) * std::max(n_rows_, 1));
  mark_rebuild(2, false);
  // The stash held every row unless there were more rows than its room (its demand, pinned_[51], is the row count)
  // or a row wider than it (pinned_[52]).
  const bool place =
      stash.cap > 0 && pinned_[51] <= static_cast<unsigned long long>(stash.cap) && pinned_[52] == 0;
  if (place)
    launch_narrow_place(stash, n_rows_, chunk_offset_.get(), rows_view(), stream_);
  else
    launch_narrow(true, pairs_view(), pv, tv, tgrid_, reach_extra, pair_rows_.get(), chunk_rows_.get(),
                  chunk_offset_.get(), rows_view(), narrow_counters_.get(), stream_);
  ++(place ? ledger_.narrow_placed : ledger_.narrow_searched);
  // Room for the next rebuild's rows, grown (never shrunk) when they outgrow it in number or width.
  if (opt_.narrow_stash && (n_rows_ > stash_cap_ || row_cap_ > stash_width_)) {
    const long long want =
        n_rows_ > stash_cap_ ? static_cast<long long>(n_rows_) + n_rows_ / 4 + 1024 : static_cast<long long>(stash_cap_);
    stash_cap_ = static_cast<int>(std::min<long long>(want, std::numeric_limits<int>::max() / kNarrowMaxRow));
    stash_width_ = std::min(kNarrowMaxRow, std::max(stash_width_, (row_cap_ + row_cap_ / 2 + 4 + 7) / 8 * 8));
    stash_row_.reserve(stash_cap_);
    stash_nbr_.reserve(static_cast<size_t>(stash_cap_) * stash_width_);
    stash_slot_.reserve(stash_cap_);
  }
  mark_rebuild(2, true);
  mark_rebuild(3, false);
  if (opt_.rows_by_count && n_rows_ > 1) {  // each pair's rows by descending partner count (CudaOptions)
    const int nr = n_rows_;
    row_keys_.reserve(nr); row_keys_sorted_.reserve(nr); row_order_.reserve(nr); row_order_sorted_.reserve(nr);
    rows_gathered_.reserve(nr);
    rnbr_gathered_.reserve(static_cast<size_t>(std::max(row_cap_, 1)) * nr);
    if (rigid_prune_) {  // sort by the partners the step will read: those within the inner skin now
      reserve_prune_buffers();
      launch_prune_pose(pairs_view(), pv, stream_);
      launch_prune_mask(rows_view(), pairs_view(), tv, cut + inner_skin(), prune_mask_.get(), prune_flag_.get(),
                        prune_counters_.get(), stream_);
    }
    launch_row_order_keys(rows_view(), row_keys_.get(), row_order_.get(), stream_,
                          rigid_prune_ ? prune_mask_.get() : nullptr);
    const int end_bit = row_order_key_bits(nP);
    size_t temp = 0;
    CLAYDEM_CUDA(gpu::sort_pairs(nullptr, temp, row_keys_.get(), row_keys_sorted_.get(), row_order_.get(),
                                 row_order_sorted_.get(), nr, 0, end_bit, stream_));
    cub_temp_.reserve(std::max<size_t>(temp, 1));
    temp = cub_temp_.capacity();
    CLAYDEM_CUDA(gpu::sort_pairs(cub_temp_.get(), temp, row_keys_.get(), row_keys_sorted_.get(), row_order_.get(),
                                 row_order_sorted_.get(), nr, 0, end_bit, stream_));
    const RigidRowsView out{nr, rows_gathered_.get(), rnbr_gathered_.get()};
    launch_gather_rows(rows_view(), row_order_sorted_.get(), out, stream_);
    rows_.swap(rows_gathered_);
    rnbr_.swap(rnbr_gathered_);
  }
  mark_rebuild(3, true);
  mark_rebuild(4, false);
  if (opt_.rows_entries) {  // the same partners flattened, one entry per template pair
    n_entries_ = 0;
    const int nr = std::max(n_rows_, 1);
    row_count_.reserve(nr); entry_offset_.reserve(nr);
    entry_row_.reserve(std::max<long long>(entries_, 1)); entry_b_.reserve(std::max<long long>(entries_, 1));
    if (n_rows_ > 0) {
      launch_row_counts(rows_view(), row_count_.get(), stream_);
      size_t temp = 0;
      CLAYDEM_CUDA(gpu::exclusive_sum(nullptr, temp, row_count_.get(), entry_offset_.get(), n_rows_, stream_));
      cub_temp_.reserve(std::max<size_t>(temp, 1));
      temp = cub_temp_.capacity();
      CLAYDEM_CUDA(gpu::exclusive_sum(cub_temp_.get(), temp, row_count_.get(), entry_offset_.get(), n_rows_, stream_));
      n_entries_ = entries_;
      launch_fill_entries(rows_view(), entry_offset_.get(), stream_);
    }
  }

  // Active platelets (the CPU backend's definition: a listed sphere pair or a sphere near a wall), wall items.
  std::vector<unsigned char> active(n_, 0);
  for (int k = 0; k < nP; ++k)
    if (prows[k] > 0) active[pij[k].x] = active[pij[k].y] = 1;
  std::vector<int2> items;
  for (size_t w = 0; w < nW; ++w)
    for (int p = 0; p < n_; ++p)
      if (wflag[w * n_ + p]) items.push_back(make_int2(static_cast<int>(w), p)), active[p] = 1;
  set_wall_items(items);
  if (opt_.scatter_in_finish) build_plate_pairs(pij, prows);
  n_active_plates_ = 0;
  for (unsigned char a : active) n_active_plates_ += a;
  n_active_spheres_ = n_rows_;
  list_entries_ = entries_;

  // The bounds restart from the new reference poses.
  CLAYDEM_CUDA(cudaMemsetAsync(status_.get(), 0, 2 * sizeof(unsigned long long), stream_));
  last_pair_bound_ = last_centre_bound_ = 0;
  if (rigid_prune_) prune_rigid();
  upload_step_lists();
  mark_rebuild(4, true);
  refresh_graphs_after_rebuild();
  sync();
  for (int k = 0; k < kRebuildStages; ++k) {
    float ms = 0;
    CLAYDEM_CUDA(cudaEventElapsedTime(&ms, rebuild_events_[2 * k], rebuild_events_[2 * k + 1]));
    ledger_.rebuild_gpu[k] += 1e-3 * ms;
  }
  phase_end(ledger_.rebuild_rest);
}

// The pruned rows' buffers for the current list sizes (grow-only; sized at a rebuild, so a prune between
// rebuilds moves no buffer the step graphs hold).
void CudaBackend::reserve_prune_buffers() {
  const int nr = std::max(n_rows_, 1), nP = std::max(pair_slots_, std::max(n_pairs_, 1));
  // The inner rows at the inner slots' stride, row_cap_ partners wide at most (both grow-only, so that a rebuild whose
  // rows fit changes neither the rows kernel's grid nor its stride).
  if (n_rows_ > inner_slots_) inner_slots_ = n_rows_ + n_rows_ / 16 + 256;
  if (row_cap_ > inner_width_) inner_width_ = std::min(row_cap_ + 2, kNarrowMaxRow);
  const size_t ni = static_cast<size_t>(std::max(inner_slots_, 1)), width = std::max(inner_width_, 1);
  inner_live_.reserve(1);
  pair_prune_q_.reserve(nP); pair_prune_t_.reserve(nP);
  prune_mask_.reserve(nr); prune_flag_.reserve(nr); prune_slot_.reserve(nr); prune_counters_.reserve(2);
  inner_rows_.reserve(ni);
  if (opt_.partner_chunks)
    inner_chunks_.reserve((width + kChunkPartners - 1) / kChunkPartners * ni);
  else
    inner_nbr_rows_.reserve(width * ni);
}

// The pruned rows from the full rows at the current poses (see rigid_prune_). No synchronisation: the kept counts
// reach pinned_[60..61] with the next one (stats()).
void CudaBackend::prune_rigid() {
  ScopeTimer timer(ledger_.prune);
  ++ledger_.prunes;
  reserve_prune_buffers();
  if (n_ > 0) {
    CLAYDEM_CUDA(cudaMemcpyAsync(prune_pos_.get(), pos_.get(), sizeof(Vec3) * n_, cudaMemcpyDeviceToDevice, stream_));
    CLAYDEM_CUDA(cudaMemcpyAsync(prune_quat_.get(), quat_.get(), sizeof(Quat) * n_, cudaMemcpyDeviceToDevice, stream_));
  }
  CLAYDEM_CUDA(cudaMemsetAsync(prune_counters_.get(), 0, 2 * sizeof(unsigned long long), stream_));
  CLAYDEM_CUDA(cudaMemsetAsync(inner_live_.get(), 0, sizeof(int), stream_));
  CLAYDEM_CUDA(cudaMemsetAsync(&status_.get()->max_prune_bound, 0, sizeof(unsigned long long), stream_));
  last_prune_bound_ = 0;
  launch_prune_pose(pairs_view(), plate_view(), stream_);
  if (n_rows_ > 0) {
    launch_prune_mask(rows_view(), pairs_view(), tmpl_view(), setup_.law.shape.cutoff + inner_skin(),
                      prune_mask_.get(), prune_flag_.get(), prune_counters_.get(), stream_);
    size_t temp = 0;
    CLAYDEM_CUDA(gpu::exclusive_sum(nullptr, temp, prune_flag_.get(), prune_slot_.get(), n_rows_, stream_));
    cub_temp_.reserve(std::max<size_t>(temp, 1));
    temp = cub_temp_.capacity();
    CLAYDEM_CUDA(gpu::exclusive_sum(cub_temp_.get(), temp, prune_flag_.get(), prune_slot_.get(), n_rows_, stream_));
    launch_prune_write(rows_view(), prune_mask_.get(), prune_flag_.get(), prune_slot_.get(), inner_rows_view(),
                       inner_live_.get(), prune_counters_.get(), stream_);
  }
  CLAYDEM_CUDA(cudaMemcpyAsync(&pinned_[60], prune_counters_.get(), 2 * sizeof(unsigned long long),
                               cudaMemcpyDeviceToHost, stream_));
}

void CudaBackend::evaluate_rigid(bool energy) {
  if (walls_need_rebuild()) rebuild();
  upload_walls();
  CLAYDEM_CUDA(cudaMemsetAsync(acc_.get(), 0, sizeof(double) * acc_words(), stream_));
  const PlateletsView pv = plate_view();
  const TemplateView tv = tmpl_view();
  const AccView av = acc_view();
  upload_step_lists();
  launch_rigid_pose(pairs_view(), pv, setup_.tmpl.bounding_radius, status_.get(), stream_);
  launch_rows(pairs_view(), pv, tv, av, energy, false);
  launch_rigid_scatter(pairs_view(), pv, av, fixed(), status_.get(), stream_, false, poses_in_rows());
  launch_wall_forces(wall_items_.get(), n_wall_items_, pv, tv, walls_dev_.get(), setup_.law, av, fixed(), energy,
                     stream_);
}

// m steps. Split (backend.cuda.step = "split"): per step kick + drift (platens move), relative poses, rows,
// scatter, walls, finish + kick. No memset: the finish kernel clears the accumulators it has read. (The wall forces
// need only the drifted poses, but on a parallel graph branch, a second stream forked and joined per step, a
// reduced step took 63 us instead of 54: session 13, H100, the same checkpoint.) Fused (the default): the same
// parts in four kernels a step, poses, rows + walls (walls_in_rows(); else poses + walls, rows), scatter, and
// finish + the next step's kick + drift (one kick + drift before the first step, one finish after the last): a
// reduced step is six small kernels in series, each mostly latency. poses_in_rows(): three, the poses' bounds as
// blocks of the rows kernel, whose rows form their pair's pose. scatter_in_finish (an even m): no scatter kernel,
// the finish gathers the pair sums (below).
void CudaBackend::enqueue_rigid_steps(int m, const Dynamics& dyn) {
  const PlateletsView pv = plate_view();
  const TemplateView tv = tmpl_view();
  const AccView av = acc_view();
  const RigidPairsView rp = step_pairs_view();  // (n: the pair slots; the kernels read the live count)
  const int n_walls = static_cast<int>(walls_.size());
  const double radius = setup_.tmpl.bounding_radius;
  const bool overlap = overlap_step();
  const bool overlap_rows = overlap && rows_waves() <= opt_.overlap_rows_waves;  // the rows and the scatter after
  // backend.cuda.scatter = "finish": step k's rows add into pair-sum buffer k % 2, and its finish gathers them and
  // clears the other buffer, so buffer 0 is clear again after an even number of steps (and buffer 1 is cleared by
  // the first step of the next such batch). An odd m (a 1-step graph, a replayed step) keeps the scatter kernel,
  // which reads and clears buffer 0 (or the pose kernel clears it before the rows).
  const bool gather = opt_.fused_step && opt_.scatter_in_finish && m % 2 == 0;
  launch_rigid_kick_drift(pv, tv, dyn, step_lists_.get(), walls_dev_.get(), av, status_.get(), stream_);
  for (int k = 0; k < m; ++k) {
    RigidPairsView rp_step = rp;
    if (gather) rp_step.acc = pair_sums(k % 2);
    Mat3* rot_copy = gather ? rot_step_.get() : nullptr;
    if (opt_.fused_step) {
      const bool in_rows = walls_in_rows(), own_poses = poses_in_rows();
      if (!own_poses)
        launch_rigid_pose_walls(rp_step, pv, radius, status_.get(), wall_items_.get(), in_rows ? 0 : item_slots_, tv,
                                walls_dev_.get(), setup_.law, av, fixed(), stream_, overlap, rot_copy);
      RowWalls row_walls;
      if (in_rows) row_walls = RowWalls{wall_items_.get(), item_slots_, walls_dev_.get()};
      RowPoses row_poses;
      if (own_poses) row_poses = RowPoses{row_pose_blocks(rp.n), radius, status_.get(), rot_copy};
      // (With own_poses the rows kernel follows the finish + kick + drift, or the first kick + drift, directly.)
      launch_rows(rp_step, pv, tv, av, false, overlap_rows, row_walls, row_poses);
      if (gather) {  // the finish gathers the pair sums (and, but after the last step, runs the next kick + drift)
        const PlatePairsView g{plate_pair_offset_.get(), plate_pair_entry_.get(), pair_sums(k % 2),
                               pair_sums((k + 1) % 2), rot_step_.get()};
        launch_rigid_gather_finish(g, rp_step, pv, tv, av, n_walls, fixed(), k + 1 < m, dyn, wall_now_.get(),
                                   wall_sum_.get(), walls_dev_.get(), status_.get(), stream_, overlap_rows);
        continue;
      }
      launch_rigid_scatter(rp, pv, av, fixed(), status_.get(), stream_, overlap_rows, own_poses);
    } else {
      launch_rigid_pose(rp, pv, radius, status_.get(), stream_);
      launch_rows(rp, pv, tv, av, false, false);
      launch_rigid_scatter(rp, pv, av, fixed(), status_.get(), stream_, false);
      launch_wall_forces(wall_items_.get(), n_wall_items_, pv, tv, walls_dev_.get(), setup_.law, av, fixed(), false,
                         stream_);
    }
    if (opt_.fused_step && k + 1 < m) {
      launch_rigid_finish_kick_drift(pv, tv, av, n_walls, fixed(), dyn, step_lists_.get(), wall_now_.get(),
                                     wall_sum_.get(), walls_dev_.get(), status_.get(), stream_, overlap);
      continue;
    }
    launch_finish(pv, tv, av, n_walls, fixed(), true, dyn, true, wall_now_.get(), wall_sum_.get(), nullptr, stream_,
                  true, status_.get());
    if (k + 1 < m) launch_rigid_kick_drift(pv, tv, dyn, step_lists_.get(), walls_dev_.get(), av, status_.get(), stream_);
  }
}

// Each platelet's pairs with rows (a pair without rows has no sums), in ascending pair index: the gathering finish's
// lists (PlatePairsView). Built here from the rebuild's downloads, a few thousand entries for a reduced sample.
void CudaBackend::build_plate_pairs(const std::vector<int2>& pij, const std::vector<int>& prows) {
  std::vector<int>& offset = plate_pair_offset_host_;
  std::vector<int>& entry = plate_pair_entry_host_;
  offset.assign(static_cast<size_t>(n_) + 1, 0);
  for (size_t k = 0; k < pij.size(); ++k)
    if (prows[k] > 0) ++offset[pij[k].x + 1], ++offset[pij[k].y + 1];
  for (int i = 0; i < n_; ++i) offset[i + 1] += offset[i];
  entry.assign(static_cast<size_t>(offset[n_]), 0);
  std::vector<int> cursor(offset.begin(), offset.end() - 1);
  for (size_t k = 0; k < pij.size(); ++k)
    if (prows[k] > 0) {
      entry[cursor[pij[k].x]++] = 2 * static_cast<int>(k);
      entry[cursor[pij[k].y]++] = 2 * static_cast<int>(k) + 1;
    }
  plate_pair_offset_.upload(offset.data(), offset.size(), stream_);
  rot_step_.reserve(static_cast<size_t>(std::max(n_, 1)));
  plate_pair_entry_.reserve(std::max<size_t>(entry.size(), 1));
  plate_pair_entry_.upload(entry.data(), entry.size(), stream_);
}

// Every buffer and size the step's launches take from the host (enqueue_rigid_steps), besides the device's StepLists.
// Pruned rows: the inner rows and slots, not the full rows, which the row order swaps at each rebuild and the step
// does not read. Without the prune, or with the entries kernel or the split step, the list sizes go in, and every
// rebuild recaptures as before.
CudaBackend::GraphKey CudaBackend::current_graph_key() const {
  GraphKey k{};
  int p = 0, q = 0;
  // (Bounds-checked: an entry added past the key's room would otherwise overwrite the key silently.)
  auto ptr = [&](const void* v) {
    if (p == static_cast<int>(std::size(k.ptr))) throw std::logic_error("cuda backend: GraphKey::ptr is full");
    k.ptr[p++] = v;
  };
  auto size = [&](long long v) {
    if (q == static_cast<int>(std::size(k.size))) throw std::logic_error("cuda backend: GraphKey::size is full");
    k.size[q++] = v;
  };
  ptr(pair_ij_.get()); ptr(pair_shift_.get()); ptr(pair_ref_q_.get()); ptr(pair_ref_t_.get()); ptr(pair_pose_.get());
  ptr(pair_acc_.get()); ptr(pair_prune_q_.get()); ptr(pair_prune_t_.get());
  ptr(inner_rows_.get()); ptr(inner_nbr_rows_.get()); ptr(inner_chunks_.get()); ptr(inner_live_.get());
  ptr(wall_items_.get()); ptr(plate_pair_offset_.get()); ptr(plate_pair_entry_.get()); ptr(rot_step_.get());
  ptr(step_lists_.get());
  // (Set at initialisation and by upload(), which invalidates the graphs itself; in the key all the same.)
  ptr(acc_.get()); ptr(pos_.get()); ptr(status_.get()); ptr(walls_dev_.get()); ptr(wall_now_.get());
  ptr(wall_sum_.get());
  const bool sized_by_lists = !rigid_prune_ || opt_.rows_entries || !opt_.fused_step;
  if (sized_by_lists) {
    ptr(rows_.get()); ptr(rnbr_.get()); ptr(entry_row_.get()); ptr(entry_b_.get());
  }
  size(pair_slots_);
  size(item_slots_);
  size(inner_slots_);
  size((poses_in_rows() ? 1 : 0) | (walls_in_rows() ? 2 : 0) |
       (overlap_step() && rows_waves() <= opt_.overlap_rows_waves ? 4 : 0));
  size(n_);
  if (sized_by_lists) {
    size(n_rows_);
    size(n_entries_);
    size(n_wall_items_);
  }
  return k;
}

// After a rebuild: the captured graphs stay valid unless a buffer moved or a slot count or form changed.
void CudaBackend::refresh_graphs_after_rebuild() {
  const GraphKey k = current_graph_key();
  if (!opt_.graphs_across_rebuilds || !graph_key_valid_ || std::memcmp(&k, &graph_key_, sizeof k) != 0) {
    invalidate_graphs();
    ++ledger_.graph_key_changes;
  }
  graph_key_ = k;
  graph_key_valid_ = true;
}

// 2^log2_steps steps as one captured graph (captured again when stale).
void CudaBackend::launch_step_graph(int log2_steps, const Dynamics& dyn) {
  auto same = [](const Dynamics& a, const Dynamics& b) {
    return a.dt == b.dt && a.gravity.x == b.gravity.x && a.gravity.y == b.gravity.y && a.gravity.z == b.gravity.z &&
           a.damping.local == b.damping.local && a.damping.viscous == b.damping.viscous;
  };
  StepGraph& sg = step_graphs_[log2_steps];
  if (sg.generation != graph_generation_ || !same(dyn, sg.dyn)) {
    ScopeTimer timer(ledger_.capture);
    ++ledger_.captures;
    cudaGraph_t g;
    CLAYDEM_CUDA(cudaStreamBeginCapture(stream_, cudaStreamCaptureModeThreadLocal));
    enqueue_rigid_steps(1 << log2_steps, dyn);
    CLAYDEM_CUDA(cudaStreamEndCapture(stream_, &g));
    // After a rebuild only the kernels' arguments change: update the executable graph in place, which costs far
    // less than instantiating it again; instantiate when the topology changed (e.g. rows appeared).
    bool updated = false;
    if (sg.exec) {
      updated = gpu::graph_exec_update(sg.exec, g);
      if (!updated) {
        ++ledger_.updates_failed;
        (void)cudaGetLastError();
        CLAYDEM_CUDA(cudaGraphExecDestroy(sg.exec));
        sg.exec = nullptr;
      }
    }
    if (!updated) CLAYDEM_CUDA(gpu::graph_instantiate(&sg.exec, g));
    CLAYDEM_CUDA(cudaGraphDestroy(g));
    sg.generation = graph_generation_;
    sg.dyn = dyn;
  }
  CLAYDEM_CUDA(cudaGraphLaunch(sg.exec, stream_));
  ++ledger_.graph_launches;
}

// m (1 .. kBatch) steps after a snapshot: the snapshot kernel, then one graph per binary digit of m, longest first
// (the same kernels in the same order as m single steps).
void CudaBackend::run_rigid_batch(int m, const Dynamics& dyn) {
  static_assert(1 << (kStepGraphs - 1) == kBatch, "the step graphs cover every batch length up to kBatch");
  upload_step_lists();  // (current already after every change: a host comparison)
  launch_batch_begin(plate_view(), snapshot_view(), walls_dev_.get(), wall_sum_.get(), status_.get(), stream_);
  for (int b = kStepGraphs - 1; b >= 0; --b)
    if (m & (1 << b)) launch_step_graph(b, dyn);
  ++batches_;
  ledger_.batched_steps += m;
  if (poses_in_rows()) ledger_.steps_poses_in_rows += m;  // (only with the fused step: walls_in_rows)
}

// Steps the platens may still move before one of them has moved half the wall items' skin (the pair skin) since the
// rebuild; the platelets' centres may take the other half.
int CudaBackend::steps_before_wall_rebuild(double dt) const {
  long long best = kBatch;
  const double half_skin = 0.5 * pair_skin();
  for (size_t w = 0; w < walls_.size(); ++w) {
    if (walls_[w].type != WallType::Plane || walls_[w].speed == 0.0) continue;
    const double moved = std::fabs(dot(walls_[w].point, walls_[w].normal) - ref_wall_pos_[w]);
    const double per_step = std::fabs(walls_[w].speed) * dt;
    best = std::min<long long>(best, static_cast<long long>(std::floor((half_skin - moved) / per_step)) - 1);
  }
  return static_cast<int>(std::max<long long>(best, 0));
}

// The adapted skin's upper limit: backend.cuda.skin_limit times the case's skin (8 by default), within the periodic
// box's reach (adapt_rigid_skin below moves the skin between the case's and this).
double CudaBackend::rigid_skin_limit() const {
  const double lo = setup_.neighbours.skin;
  return std::max(lo, std::min(opt_.skin_limit_factor * lo, max_rigid_skin_));
}

void CudaBackend::set_rigid_skin(double s) {
  if (s == rigid_skin_) return;
  ScopeTimer timer(ledger_.skin_change);
  rigid_skin_ = s;
  ++ledger_.skin_changes;
  build_template_grid();
  upload_step_lists();  // the kernels read the skins from the device (StepLists): no launch changed
}

// Before a rebuild the motion forced. A larger skin makes lists last longer but steps dearer (more template
// pairs to skip), so the skin follows the measured cost: the host time per step of the list that ends here
// (its batches and the rebuild that made it) is compared with that of the previous list, and the skin keeps
// moving by x1.25 in the direction that lowered it (turning when it rose). A list that lasted less than two
// batches, or whose rebuild took more than a quarter of its time, always grows it: reduced B's early settle (H100,
// session 21) rebuilt every 72 steps at 2 ms each against ~1 ms a batch, while the cost comparison, fooled by the
// growing speeds, wandered (7511 skin changes in 8378 rebuilds, at 0.02 um of the 0.04 allowed). Limits: the case's
// skin and rigid_skin_limit(). The forces do not depend on the skin, so neither does the trajectory (fixed mode:
// bitwise), only the cost.
void CudaBackend::adapt_rigid_skin() {
  if (!opt_.adaptive_skin) return;
  const double lo = setup_.neighbours.skin, hi = rigid_skin_limit();
  const double spent = (ledger_.batches - batches_at_rebuild_) + last_rebuild_s_;
  const double cost = steps_since_rebuild_ > 0 ? spent / static_cast<double>(steps_since_rebuild_) : 0.0;
  if (steps_since_rebuild_ < 2 * kBatch || (opt_.skin_grows_on_rebuild_share && last_rebuild_s_ > 0.25 * spent))
    skin_direction_ = 1;
  else if (last_list_cost_ > 0 && cost > 1.02 * last_list_cost_) skin_direction_ = -skin_direction_;
  last_list_cost_ = cost;
  double s = skin_direction_ > 0 ? 1.25 * rigid_skin_ : rigid_skin_ / 1.25;
  s = std::min(hi, std::max(lo, s));
  if (s == lo || s == hi) skin_direction_ = s == lo ? 1 : -1;  // at a limit: the next move leaves it
  set_rigid_skin(s);
}

// Batches of up to kBatch steps with one synchronisation each. After a batch the host reads the largest
// relative-motion and centre bounds: it rebuilds when, growing as in the last batch, they would reach their
// limits within two more batches. A batch in which a limit was reached (a force may have missed a pair) is
// undone from its snapshot and replayed one step at a time with a rebuild as soon as a bound passes 50% of its
// limit, so every step is computed from a valid list: the trajectory is the one of a per-step check.
void CudaBackend::advance_rigid(int n_steps, const Dynamics& dyn) {
  ScopeTimer advance_timer(ledger_.advance);
  ++ledger_.advance_calls;
  if (!forces_valid_) compute_forces();
  CLAYDEM_CUDA(cudaMemsetAsync(wall_sum_.get(), 0, sizeof(double) * kMaxWalls * kWallStride, stream_));
  CLAYDEM_CUDA(cudaMemsetAsync(acc_view().counters + 2, 0, sizeof(unsigned long long), stream_));
  CLAYDEM_CUDA(cudaMemsetAsync(&status_.get()->nonfinite, 0, 3 * sizeof(int), stream_));
  upload_walls();
  wall_samples_ = 0;
  status_nonfinite_ = status_range_ = false;
  auto read_status = [&]() {
    RigidStatus st;
    CLAYDEM_CUDA(cudaMemcpyAsync(&pinned_[40], status_.get(), sizeof(RigidStatus), cudaMemcpyDeviceToHost, stream_));
    download_walls();  // synchronises
    std::memcpy(&st, &pinned_[40], sizeof(RigidStatus));
    return st;
  };
  auto bounds = [](const RigidStatus& st, double& pb, double& cb, double& ib) {
    std::memcpy(&pb, &st.max_pair_bound, sizeof(double));
    std::memcpy(&cb, &st.max_centre_bound, sizeof(double));
    std::memcpy(&ib, &st.max_prune_bound, sizeof(double));
  };
  int done = 0;
  bool mirror_taken = false;
  while (done < n_steps) {
    // As the batch's kernels had them: the rows' skin, half the pair list's (the centres' limit), the inner skin.
    const double skin = rigid_skin_, half_skin = 0.5 * pair_skin(), inner = inner_skin();
    int m = std::min({kBatch, n_steps - done, steps_before_wall_rebuild(dyn.dt)});
    if (m <= 0) {
      ++ledger_.wall_rebuilds;
      rebuild();
      m = std::min({kBatch, n_steps - done, steps_before_wall_rebuild(dyn.dt)});
      if (m <= 0) m = 1;  // a platen faster than half the skin per step: rebuild every step
    }
    const std::vector<Wall> walls_before = walls_;
    auto tb = Clock::now();
    CLAYDEM_CUDA(cudaEventRecord(batch_start_, stream_));
    run_rigid_batch(m, dyn);
    CLAYDEM_CUDA(cudaEventRecord(batch_end_, stream_));
    // The advance's last batch also packs the host mirror, which the status read's synchronisation then covers:
    // the report() and download() that follow an advance need no round trip of their own (a reduced servo period
    // of 20 steps paid ~38 us for one, session 19). Dropped after a replay, which changes the state; a look-ahead
    // rebuild or prune after the batch changes none of what the mirror holds (the platelets' state, the wall
    // values, the pair counters, the status' non-finite and range flags), and report() takes the list figures
    // from the host (GPU test TheBatchMirrorIsAFreshMirror).
    const bool last_batch = done + m >= n_steps;
    if (last_batch) enqueue_mirror();
    mirror_taken = last_batch;
    RigidStatus st = read_status();
    ledger_.batches += std::chrono::duration<double>(Clock::now() - tb).count();
    float gpu_ms = 0;
    CLAYDEM_CUDA(cudaEventElapsedTime(&gpu_ms, batch_start_, batch_end_));  // both done: read_status synchronised
    ledger_.batches_gpu += 1e-3 * gpu_ms;
    double pb, cb, ib;
    bounds(st, pb, cb, ib);
    if (st.violation) {
      ScopeTimer replay_timer(ledger_.replay);
      mirror_taken = false;
      ++replays_;
      launch_batch_restore(plate_view(), snapshot_view(), walls_dev_.get(), wall_sum_.get(), stream_);
      walls_ = walls_before;
      if (st.violation & 3) {
        rebuild();
      } else {  // only the pruned rows went stale: the motion outran the look-ahead, so the inner skin grows
        if (inner_fraction_ < 1) {
          inner_fraction_ = std::min(1.0, 1.5 * inner_fraction_);
          upload_step_lists();  // the pose blocks read the inner skin from the device
        }
        ++ledger_.replay_prunes, prune_rigid();
      }
      for (int k = 0; k < m; ++k) {
        // One step from a fresh list; a step that still outruns the skin is undone and retried with a skin twice
        // as large (up to the adaptive limit): a platen or a collision faster than the case's skin per step.
        for (;;) {
          const std::vector<Wall> walls_step = walls_;
          launch_batch_begin(plate_view(), snapshot_view(), walls_dev_.get(), wall_sum_.get(), status_.get(), stream_);
          enqueue_rigid_steps(1, dyn);
          st = read_status();
          if (!st.violation) break;
          if (rigid_skin_ >= rigid_skin_limit())
            throw std::runtime_error("cuda backend (rigid path): in one step a platelet pair moved more than half the "
                                     "largest neighbour skin the path adapts to: the time step is far too large for "
                                     "the velocities (or the run has diverged); reduce time.factor or time.dt");
          launch_batch_restore(plate_view(), snapshot_view(), walls_dev_.get(), wall_sum_.get(), stream_);
          walls_ = walls_step;
          set_rigid_skin(std::min(rigid_skin_limit(), 2 * rigid_skin_));
          ++ledger_.replay_rebuilds;
          rebuild();
        }
        bounds(st, pb, cb, ib);
        ++steps_since_rebuild_;
        if (pb >= 0.5 * rigid_skin_ || cb >= 0.25 * pair_skin()) ++ledger_.replay_rebuilds, adapt_rigid_skin(), rebuild();
        else if (rigid_prune_ && ib >= 0.5 * inner_skin()) ++ledger_.replay_prunes, prune_rigid();
      }
    } else {
      const double gp = std::max(0.0, pb - last_pair_bound_), gc = std::max(0.0, cb - last_centre_bound_);
      last_pair_bound_ = pb;
      last_centre_bound_ = cb;
      steps_since_rebuild_ += m;
      const bool by_pairs = pb + 2 * gp >= 0.9 * skin, by_centres = cb + 2 * gc >= 0.9 * half_skin;
      if (by_pairs || by_centres) {
        ++ledger_.lookahead_rebuilds;
        ledger_.lookahead_by_centres += !by_pairs;
        adapt_rigid_skin(), rebuild();
      } else if (rigid_prune_) {  // the same look-ahead for the pruned rows, against the inner skin
        const double gi = std::max(0.0, ib - last_prune_bound_);
        last_prune_bound_ = ib;
        if (ib + 2 * gi >= 0.9 * inner) ++ledger_.lookahead_prunes, prune_rigid();
      }
    }
    status_nonfinite_ = status_nonfinite_ || st.nonfinite;
    status_range_ = status_range_ || st.out_of_range;
    wall_samples_ += m;
    steps_ += m;
    stat_steps_ += m;
    done += m;
  }
  forces_valid_ = true;
  last_gravity_ = dyn.gravity;
  mirror_fresh_ = mirror_taken;
  mirror_with_batch_ += mirror_taken;
}

void CudaBackend::compute_forces() {
  mirror_fresh_ = false;
  evaluate(false);
  launch_finish(plate_view(), tmpl_view(), acc_view(), static_cast<int>(walls_.size()), fixed(), false, Dynamics{},
                false, wall_now_.get(), wall_sum_.get(), flag_.get(), stream_, rigid_, status_.get());
  forces_valid_ = true;
}

double CudaBackend::potential_energy() {
  mirror_fresh_ = false;
  evaluate(true);
  launch_finish(plate_view(), tmpl_view(), acc_view(), static_cast<int>(walls_.size()), fixed(), false, Dynamics{},
                false, wall_now_.get(), wall_sum_.get(), flag_.get(), stream_, rigid_, status_.get());
  forces_valid_ = true;
  double e = 0;
  CLAYDEM_CUDA(cudaMemcpyAsync(&pinned_[8], acc_view().energy, sizeof(double), cudaMemcpyDeviceToHost, stream_));
  sync();
  std::memcpy(&e, &pinned_[8], sizeof(double));
  return e;
}

void CudaBackend::advance(int n_steps, const Dynamics& dyn) {
  if (!(dyn.dt > 0)) throw std::invalid_argument("advance: time step must be positive");
  mirror_fresh_ = false;
  if (rigid_) {
    advance_rigid(n_steps, dyn);
    return;
  }
  ScopeTimer advance_timer(ledger_.advance);
  ++ledger_.advance_calls;
  if (!forces_valid_) compute_forces();
  const double half_skin = 0.5 * setup_.neighbours.skin;
  const double half_inner = prune_enabled_ ? 0.5 * kInnerSkinFraction * setup_.neighbours.skin : 1e300;
  CLAYDEM_CUDA(cudaMemsetAsync(wall_sum_.get(), 0, sizeof(double) * kMaxWalls * kWallStride, stream_));
  CLAYDEM_CUDA(cudaMemsetAsync(&status_.get()->nonfinite, 0, 3 * sizeof(int), stream_));
  status_nonfinite_ = status_range_ = false;
  wall_samples_ = 0;
  int* flag_host = reinterpret_cast<int*>(&pinned_[16]);
  for (int step = 0; step < n_steps; ++step) {
    launch_kick_drift(plate_view(), tmpl_view(), dyn, half_skin, half_inner, flag_.get(), stream_);
    for (auto& w : walls_)
      if (w.type == WallType::Plane && w.speed != 0.0) w.point += (w.speed * dyn.dt) * w.normal;
    // The one per-step synchronisation: 4 bytes saying whether any sphere may have moved half the skin
    // (bit 0: rebuild) or half the inner skin (bit 1: prune).
    CLAYDEM_CUDA(cudaMemcpyAsync(flag_host, flag_.get(), sizeof(int), cudaMemcpyDeviceToHost, stream_));
    sync();
    if (*flag_host & 1) rebuild();
    else if (*flag_host & 2) prune_due_ = true;
    evaluate(false);
    launch_finish(plate_view(), tmpl_view(), acc_view(), static_cast<int>(walls_.size()), fixed(), true, dyn, true,
                  wall_now_.get(), wall_sum_.get(), flag_.get(), stream_, false, status_.get());
    ++wall_samples_;
    ++steps_;
    ++stat_steps_;
  }
  forces_valid_ = true;
  last_gravity_ = dyn.gravity;
  sync();
}

void CudaBackend::scale_velocities(double factor) {
  ScopeTimer timer(ledger_.scale);
  ++ledger_.scales;
  mirror_fresh_ = false;
  launch_scale_velocities(plate_view(), factor, stream_);  // in place: the product the host would form, bitwise
  sync();
}

StepReport CudaBackend::report() {
  ScopeTimer timer(ledger_.report);
  ++ledger_.reports;
  refresh_mirror();
  const PlateletTemplate& t = setup_.tmpl;
  const HostMirrorRow* m = mirror_rows();
  const HostMirrorTail& tail = mirror_tail();
  const RigidStatus& st = tail.status;
  const double* wn = tail.wall_now;
  const double* ws = tail.wall_sum;
  StepReport r;
  r.steps_done = steps_;
  for (int p = 0; p < n_; ++p) {
    const Vec3 v = m[p].vel, l = m[p].angmom, f = m[p].force;
    const double c = m[p].contact;
    r.kinetic_energy += kinetic_energy(v, l, t.mass, t.inertia);
    r.max_speed = std::max(r.max_speed, norm(v));
    r.sum_net_force += norm(f + t.mass * last_gravity_);
    r.sum_contact_force += c;
    r.max_contact_sum = std::max(r.max_contact_sum, c);
    if (!std::isfinite(norm(f) + norm(v) + norm(l) + c)) r.nonfinite = true;
  }
  // Sphere path: full list, each pair seen from both sides; rigid path: each pair once.
  r.interacting_pairs = static_cast<long long>(rigid_ ? tail.counters[0] : tail.counters[0] / 2);
  r.wall_pairs = static_cast<long long>(tail.counters[1]);
  r.clamped_pairs = static_cast<long long>(tail.counters[2]);
  r.nonfinite = r.nonfinite || st.nonfinite || status_nonfinite_;
  r.sum_out_of_range = fixed() && (st.out_of_range || status_range_);
  r.list_pairs = rigid_ ? list_entries_ : list_entries_ / 2;
  r.active_platelets = n_active_plates_;
  r.rebuilds = rebuilds_;
  const size_t nW = walls_.size();
  r.wall_force.resize(nW); r.wall_force_mean.resize(nW); r.wall_normal.resize(nW); r.wall_normal_mean.resize(nW);
  for (size_t w = 0; w < nW; ++w) {
    const double* a = &wn[w * kWallStride];
    const double* b = &ws[w * kWallStride];
    r.wall_force[w] = {a[0], a[1], a[2]};
    r.wall_normal[w] = a[3];
    const double k = wall_samples_ ? 1.0 / wall_samples_ : 0.0;
    r.wall_force_mean[w] = wall_samples_ ? Vec3{k * b[0], k * b[1], k * b[2]} : r.wall_force[w];
    r.wall_normal_mean[w] = wall_samples_ ? k * b[3] : a[3];
  }
  return r;
}

std::string CudaBackend::time_ledger() const {
  const Ledger& l = ledger_;
  const long long batches = batches_;
  std::string out;
  auto line = [&](const char* what, double sec, long long n, const char* unit) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "  %-30s %10.3f s  %10lld %-10s %9.3f ms each\n", what, sec, n, unit,
                  n ? 1e3 * sec / n : 0.0);
    out += buf;
  };
  line("advance (all)", l.advance, stat_steps_, "steps");
  if (rigid_) {
    line("  batches (launch + status)", l.batches, batches, "batches");
    line("    of them graph launches", 0.0, l.graph_launches, "launches");
    line("    on the GPU (events)", l.batches_gpu, batches, "batches");
    line("    captures (+ exec update)", l.capture, l.captures, "captures");
    line("  replays (step by step)", l.replay, replays_, "replays");
  }
  line("rebuilds (all callers)", l.rebuild, l.rebuilds, "rebuilds");
  if (rigid_) line("skin changes (template grid)", l.skin_change, l.skin_changes, "changes");
  if (rigid_ && l.rebuilds > 0) {
    char buf[320];
    const double per = 1e3 / static_cast<double>(l.rebuilds);
    std::snprintf(buf, sizeof buf, "    each: %.3f ms to the pair count, %.3f to the row counts, %.3f the rest (fill, "
                  "order, wall items, prune)\n", l.rebuild_pairs * per, l.rebuild_counts * per, l.rebuild_rest * per);
    out += buf;
    std::snprintf(buf, sizeof buf, "    on the GPU (events): %.3f ms wall flags and pairs, %.3f sort and narrow counts, "
                  "%.3f narrow fill, %.3f row order, %.3f the rest\n", l.rebuild_gpu[0] * per, l.rebuild_gpu[1] * per,
                  l.rebuild_gpu[2] * per, l.rebuild_gpu[3] * per, l.rebuild_gpu[4] * per);
    out += buf;
    std::snprintf(buf, sizeof buf, "    narrow fill: %lld placed the count pass's stashed rows (stash %d partners wide), "
                  "%lld searched again (backend.cuda.narrow); the step graphs captured again after %lld rebuilds "
                  "(slots or buffers changed)\n", l.narrow_placed, stash_width_, l.narrow_searched,
                  l.graph_key_changes);
    out += buf;
  }
  if (rigid_prune_) {
    line("prunes (host, asynchronous)", l.prune, l.prunes, "prunes");
    char buf[200];
    std::snprintf(buf, sizeof buf, "    look-ahead %lld, in replays %lld; inner skin %.4g um (%.3g of the skin)\n",
                  l.lookahead_prunes, l.replay_prunes, inner_skin(), inner_fraction_);
    out += buf;
  }
  if (rigid_) {
    char buf[200];
    std::snprintf(buf, sizeof buf,
                  "    look-ahead %lld (%lld by the centres alone), platen %lld, in replays %lld; failed graph updates "
                  "%lld; skin %.4g um (case %.4g, %lld changes), pair list's %.4g um\n",
                  l.lookahead_rebuilds, l.lookahead_by_centres, l.wall_rebuilds, l.replay_rebuilds, l.updates_failed,
                  rigid_skin_, setup_.neighbours.skin, l.skin_changes, pair_skin());
    out += buf;
    std::snprintf(buf, sizeof buf, "    poses formed in the rows kernel for %lld of %lld batched steps (backend.cuda.poses)\n",
                  l.steps_poses_in_rows, l.batched_steps);
    out += buf;
  }
  line("report()", l.report, l.reports, "calls");
  {
    char buf[160];
    std::snprintf(buf, sizeof buf, "    host mirrors: %lld with an advance's last batch, %lld with their own round trip\n",
                  mirror_with_batch_, mirror_round_trips_);
    out += buf;
  }
  line("download()", l.transfer, l.transfers, "calls");
  line("scale_velocities()", l.scale, l.scales, "calls");
  return out;
}

CudaStats CudaBackend::stats() const {
  CudaStats s;
  s.steps = stat_steps_;
  s.rebuilds = stat_rebuilds_;
  s.rebuild_seconds = stat_rebuild_s_;
  s.active_spheres = n_active_spheres_;
  s.list_capacity = rigid_ ? row_cap_ : cap_;
  s.list_entries = list_entries_;
  s.prunes = prunes_;
  s.inner_entries = prune_enabled_ ? static_cast<long long>(pinned_[32]) : list_entries_;
  s.cells = cells_;
  s.device_bytes = device_bytes_counter();
  // What one step must move through device memory at least (see bench/NOTES.md): positions kernel reads the
  // packed id and writes the position (4 + 32 B a sphere); the pair kernel reads the id, the position and the
  // count of its own sphere (4 + 32 + 4 B) and each list entry (4 B), neighbour positions assumed cached;
  // platelets and walls are ~1 KB a platelet.
  s.step_bytes = static_cast<size_t>(n_active_spheres_) * 76 + static_cast<size_t>(s.inner_entries) * 4 +
                 static_cast<size_t>(n_) * 1024 + static_cast<size_t>(n_wall_items_) * 64;
  s.device_name = device_name_;
  s.path = rigid_ ? "rigid" : "sphere";
  s.mirror_round_trips = mirror_round_trips_;
  s.mirror_with_batch = mirror_with_batch_;
  s.batched_steps = ledger_.batched_steps;
  s.narrow_placed = ledger_.narrow_placed;
  s.narrow_searched = ledger_.narrow_searched;
  s.captures = ledger_.captures;
  s.graph_key_changes = ledger_.graph_key_changes;
  s.skin_changes = ledger_.skin_changes;
  s.steps_poses_in_rows = ledger_.steps_poses_in_rows;
  if (rigid_) {
    // Rigid path, per step (bench/NOTES.md v4): rows read their header (16 B), their partners (2 B each) and a's
    // template record (32 B); pairs write and read their pose (96 B) and accumulators (64 B), and scatter reads
    // the poses of both platelets again; the platelets ~1 KB each as before. Partner template records (32 B per
    // entry) are not counted: they come from the 400 KB template, which stays in L2.
    s.platelet_pairs = n_pairs_;
    s.rows = n_rows_;
    s.inner_entries = entries_;
    s.prunes = ledger_.prunes;
    s.inner_rows = n_rows_;
    if (rigid_prune_) {  // what the step reads: the rows and partners of the last prune
      s.inner_entries = static_cast<long long>(pinned_[60]);
      s.inner_rows = static_cast<long long>(pinned_[61]);
    }
    s.step_bytes = static_cast<size_t>(s.inner_rows) * (16 + 32) + static_cast<size_t>(s.inner_entries) * 2 +
                   static_cast<size_t>(n_pairs_) * (96 * 2 + 64 * 2 + 24) + static_cast<size_t>(n_) * 1024 +
                   static_cast<size_t>(n_wall_items_) * 64;
    // Per entry: R o_b + t and the distance test (~18 FP64 operations); per interacting entry another ~40 (the
    // reciprocal square root, the law, the force vector and the sums). Interacting entries from the last step.
    s.fp64_per_step = 18.0 * s.inner_entries + 40.0 * static_cast<double>(pinned_[24]);
  }
  s.replays = replays_;
  s.batches = batches_;
  return s;
}

}  // namespace

std::string to_string(Precision p) { return p == Precision::Double ? "double" : "mixed"; }
std::string to_string(Reduction r) { return r == Reduction::Fixed ? "fixed" : "atomic"; }

std::unique_ptr<Backend> make_cuda_backend(const CudaOptions& options) {
  return std::make_unique<CudaBackend>(options);
}

CudaStats stats(Backend& b) {
  auto* c = dynamic_cast<CudaBackend*>(&b);
  if (!c) throw std::invalid_argument("cuda::stats: not a CUDA backend");
  return c->stats();
}

void reset_stats(Backend& b) {
  auto* c = dynamic_cast<CudaBackend*>(&b);
  if (!c) throw std::invalid_argument("cuda::reset_stats: not a CUDA backend");
  c->reset_stats();
}

double copy_bandwidth(size_t bytes, int repeats) {
  DeviceArray<char> a, b;
  a.reserve(bytes);
  b.reserve(bytes);
  CLAYDEM_CUDA(cudaMemset(a.get(), 1, bytes));
  cudaEvent_t e0, e1;
  CLAYDEM_CUDA(cudaEventCreate(&e0));
  CLAYDEM_CUDA(cudaEventCreate(&e1));
  float best = 1e30f;
  for (int r = 0; r < repeats + 1; ++r) {
    CLAYDEM_CUDA(cudaEventRecord(e0));
    CLAYDEM_CUDA(cudaMemcpy(b.get(), a.get(), bytes, cudaMemcpyDeviceToDevice));
    CLAYDEM_CUDA(cudaEventRecord(e1));
    CLAYDEM_CUDA(cudaEventSynchronize(e1));
    float ms = 0;
    CLAYDEM_CUDA(cudaEventElapsedTime(&ms, e0, e1));
    if (r > 0) best = std::min(best, ms);  // the first copy warms up
  }
  cudaEventDestroy(e0);
  cudaEventDestroy(e1);
  return 2.0 * static_cast<double>(bytes) / (best * 1e-3);
}

std::string device_name() {
  int dev = 0;
  CLAYDEM_CUDA(cudaGetDevice(&dev));
  cudaDeviceProp prop;
  CLAYDEM_CUDA(cudaGetDeviceProperties(&prop, dev));
  return prop.name;
}

void memory_info(size_t& free_bytes, size_t& total_bytes) { CLAYDEM_CUDA(cudaMemGetInfo(&free_bytes, &total_bytes)); }

}  // namespace claydem::cuda

namespace claydem {

bool cuda_backend_available() {
  int n = 0;
  return cudaGetDeviceCount(&n) == cudaSuccess && n > 0;
}

std::unique_ptr<Backend> make_cuda_backend() {
  if (!cuda_backend_available()) return nullptr;
  return cuda::make_cuda_backend(cuda::CudaOptions{});  // defaults; the host passes the case's [backend]
}

}  // namespace claydem
