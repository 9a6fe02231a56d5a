// Views and launchers of the rigid path (rigid_pairs.cu). Included only by .cu files.
#pragma once
#include "claydem/rigid_pairs.hpp"
#include "kernels.hpp"

namespace claydem::cuda {

constexpr int kPairStride = 8;  // per platelet pair: F (3), tau_i (3), sum |f| (1), pad; in i's frame

// In-plane cell grid over each template variant in its body frame, for the narrow phase: cells of the largest
// sphere-pair reach, so the partners of a sphere lie in the 3 x 3 cells around its projection.
struct TemplateGridView {
  double origin[2];
  double cell;
  int nx, ny;
  const int* start;           // per variant nx*ny + 1 offsets into idx
  const unsigned short* idx;  // per variant t.n sphere indices grouped by cell
  double zc;                  // largest |z| of a sphere centre
};

// The rigid step's list sizes and skins on the device (CudaBackend::step_lists_), which the step's kernels read
// instead of taking them as arguments: a rebuild or a skin change then changes no kernel argument, and the captured
// step graphs stay valid (bench/NOTES.md v23). The launches size their grids by the lists' slots, which grow rarely.
struct StepLists {
  int n_pairs = 0;            // platelet pairs listed (a step's RigidPairsView::n is the pair slots)
  int n_wall_items = 0;       // wall items listed (a step's wall blocks are the item slots)
  double skin = 0;            // the rows' skin: a pair bound at or beyond it sets violation bit 0
  double inner_skin = 0;      // the pruned rows' skin (0: not pruned): bit 2
  double half_pair_skin = 0;  // the centres' limit, half the pair list's skin: bit 1
};

struct RigidPairsView {
  int n;
  const int2* ij;    // platelets (i, j), i of the lower stable id: the frame the pair is summed in
  const Vec3* shift; // periodic image added to x_j
  Quat* ref_q;       // relative orientation at the rebuild
  Vec3* ref_t;       // relative translation at the rebuild
  RelPose* pose;     // this step's relative pose
  void* acc;         // n x kPairStride (long long in fixed mode, double otherwise)
  // Pruned rows (backend.cuda.prune): the relative pose at the last prune; nullptr when the rows are not pruned.
  Quat* prune_q = nullptr;
  Vec3* prune_t = nullptr;
  // The live counts and skins (always set by the backend): kernels take the pair count from here, not from n.
  const StepLists* lists = nullptr;
};

// backend.cuda.scatter = "finish": each platelet's pairs, so that the finish kernel gathers the pair sums instead of
// a scatter kernel adding them with atomics. Platelet i's entries are entry[offset[i] .. offset[i + 1]), each 2k
// when i is pair k's first platelet and 2k + 1 when its second, in ascending k (built on the host at a rebuild).
// Only pairs with rows are listed (a pair without rows has no sums). The pair sums alternate between two buffers
// step by step within a batch (step s of it adds into buffer s % 2): a pair is read by its two platelets' entries,
// possibly in two blocks, so neither can clear it in the step that reads it; the first platelet's entry clears it in
// the other buffer, which the step before read and the next step adds into.
struct PlatePairsView {
  const int* offset = nullptr;  // n + 1
  const int* entry = nullptr;
  const void* sums = nullptr;   // this step's pair sums (n_pairs x kPairStride)
  void* clear = nullptr;        // the other buffer, cleared pair by pair
  // The step's rotations, copied by the pose blocks (copy_rotations): the finish kernel's kick + drift overwrites
  // p.rot while other blocks still gather with the rotations of the pairs' first platelets.
  const Mat3* rot = nullptr;
};

struct RigidRowsView {
  int n;                      // rows (of the pruned list: its capacity, and the partners' column stride)
  int4* row;                  // (pair, template record of a, first record of j's variant, partners)
  unsigned short* nbr;        // column-major partners b of j
  // backend.cuda.rows = "entries": the same template pairs flattened, row after row, one thread each
  long long n_entries = 0;
  int* entry_row = nullptr;           // the row of entry k
  unsigned short* entry_b = nullptr;  // its partner b
  const int* live = nullptr;  // the pruned list's row count, on the device (nullptr: n); see launch_prune_write
  // The pruned list's partners as chunks of eight 16-bit indices (uint4), chunk c of row r at chunk[c * n + r]
  // (nbr unused): one 16-byte load brings a row's first eight partners, so a row waits for memory once, not once
  // a partner. nullptr: the column-major nbr above.
  uint4* chunk = nullptr;
};
constexpr int kChunkPartners = 8;

// Device status of the rigid path, read by the host after each batch.
struct RigidStatus {
  unsigned long long max_pair_bound;    // largest relative-motion bound since the rebuild (double bits)
  unsigned long long max_centre_bound;  // largest platelet centre displacement since the rebuild (double bits)
  unsigned long long max_prune_bound;   // largest relative-motion bound since the last prune (double bits)
  int violation;                        // in this batch: bit 0 pair bound >= skin, bit 1 centre >= skin/2,
                                        // bit 2 prune bound >= the inner skin
  int nonfinite;                        // a non-finite position, velocity, angular momentum or force
  int out_of_range;                     // a value beyond the fixed-point range
  int pad;
};

// The host's view of the device state, packed by one kernel and brought back by one copy (report() and download()
// of the same state share it): one row per platelet, then the walls, counters and status.
struct HostMirrorRow {
  Vec3 pos;
  Quat quat;
  Vec3 vel, angmom, force, torque;
  double contact;
};
struct HostMirrorTail {
  double wall_now[kMaxWalls * kWallStride];
  double wall_sum[kMaxWalls * kWallStride];
  unsigned long long counters[3];
  RigidStatus status;
  double wall_stiffness;  // of the stiffness wall (Backend::stiffness_wall); 0 when none was named (the host reads
                          // it only for the wall it named)
};

// Copies of the evolving state at the start of a batch, for a replay.
struct Snapshot {
  Vec3 *pos, *vel, *angmom, *force, *torque;
  Quat* quat;
  double* contact;
  WallsView* walls;
  double* wall_sum;
};

// Platelet pairs within reach, appended in any order with their sort keys: (id_i * id_span + id_j) << kPairImageBits
// | the periodic image's code, ids below id_span (at most 2^24), so the keys take pair_key_bits(id_span) bits.
constexpr int kPairImageBits = 15;
inline int pair_key_bits(int id_span) {
  int bits = 0;
  const unsigned long long top = static_cast<unsigned long long>(id_span) * static_cast<unsigned long long>(id_span);
  while (bits < 64 && (1ull << bits) < top) ++bits;
  return kPairImageBits + bits;
}
void launch_broad_pairs(const PlateletsView& p, const int* ids, int id_span, const BoxView& box, double reach, int cap,
                        int2* ij, Vec3* shift, unsigned long long* keys, int* vals, unsigned* count, cudaStream_t s);
void launch_gather_pairs(const int* order, int n, const int2* ij_in, const Vec3* shift_in, int2* ij, Vec3* shift,
                         cudaStream_t s);
// backend.cuda.narrow = "stash": the count pass keeps the rows it found, in the order its warps reserve room (one
// atomic a warp with rows, counters[3]), so that the fill places them instead of searching again. cap rows of
// kMaxRow partners (column-major at stride cap); slot[s] = (chunk, rank in the chunk) of stashed row s, whose final
// place is chunk_offset[chunk] + rank: the search's own place, so the rows are the fill pass's to the bit. When the
// rows outnumber cap, no warp past it writes, and the caller searches again (cap 0: nothing is stashed).
struct NarrowStash {
  int cap = 0;
  int width = 0;  // partners a stashed row may hold: rows with more are counted (counters[4]) and not stashed
  int4* row = nullptr;
  unsigned short* nbr = nullptr;
  int2* slot = nullptr;
};
constexpr int kNarrowMaxRow = 48;  // the narrow phase's partners of one sphere a (rigid_pairs.cu's kMaxRow)
constexpr int kNarrowCounters = 5;  // longest row, entries, overflowed partners, rows (the stash's demand),
                                     // rows wider than the stash

// The narrow phase, one warp per (pair, chunk of narrow_chunks(t)): count (pair_rows zeroed by the caller, chunk_rows
// written, and with a stash the rows kept), then, after an exclusive scan of chunk_rows into chunk_offset, fill
// (search again) or place (the stash's rows, launch_narrow_place).
int narrow_chunks(const TemplateView& t);
void launch_narrow(bool fill, const RigidPairsView& pv, const PlateletsView& p, const TemplateView& t,
                   const TemplateGridView& g, double reach_extra, int* pair_rows, int* chunk_rows,
                   const int* chunk_offset, const RigidRowsView& out, unsigned long long* counters, cudaStream_t s,
                   const NarrowStash& stash = {});
void launch_narrow_place(const NarrowStash& stash, int n_stashed, const int* chunk_offset, const RigidRowsView& out,
                         cudaStream_t s);
// lists: the centres' limit (StepLists::half_pair_skin) for the status' bit 1.
void launch_rigid_kick_drift(const PlateletsView& p, const TemplateView& t, const Dynamics& dyn, const StepLists* lists,
                             WallsView* walls, const AccView& acc, RigidStatus* st, cudaStream_t s);
// The fused step (backend.cuda.step = "fused"): step n's finish with step n + 1's kick + drift in one kernel, and
// the relative poses with the wall items in one kernel unless the rows kernel has them (RowWalls, rigid_pairs.cu).
// overlap (here, and for the rows and the scatter): launched as a programmatic dependent of the kernel before
// (backend.cuda.overlap, grid_dependency.cuh).
void launch_rigid_finish_kick_drift(const PlateletsView& p, const TemplateView& t, const AccView& acc, int n_walls,
                                    bool fixed, const Dynamics& dyn, const StepLists* lists, double* wall_now,
                                    double* wall_sum, WallsView* walls, RigidStatus* st, cudaStream_t s,
                                    bool overlap);
// The fused step's finish that gathers each platelet's pair sums (PlatePairsView; a block's threads gather those of
// kWarpSize platelets, its first warp finishes them and, with kick_drift, runs the next step's kick + drift, as
// launch_rigid_finish_kick_drift does; without it, the batch's last finish, as launch_finish does). pv: the pairs (their platelets, and poses for the partner torque).
void launch_rigid_gather_finish(const PlatePairsView& g, const RigidPairsView& pv, const PlateletsView& p,
                                const TemplateView& t, const AccView& acc, int n_walls, bool fixed, bool kick_drift,
                                const Dynamics& dyn, double* wall_now, double* wall_sum,
                                WallsView* walls, RigidStatus* st, cudaStream_t s, bool overlap);
// n_items: the wall blocks (the items' slots; the live count is pv.lists->n_wall_items).
void launch_rigid_pose_walls(const RigidPairsView& pv, const PlateletsView& p, double radius,
                             RigidStatus* st, const int2* items, int n_items, const TemplateView& t,
                             const WallsView* walls, const LawTable& law, const AccView& acc, bool fixed,
                             cudaStream_t s, bool overlap, Mat3* rot_copy = nullptr);
void launch_rigid_pose(const RigidPairsView& pv, const PlateletsView& p, double radius, RigidStatus* st,
                       cudaStream_t s);
// Wall items evaluated by the rows kernel, one block each after the rows (backend.cuda.walls = "rows").
struct RowWalls {
  const int2* items = nullptr;
  int n_items = 0;  // the wall blocks: the items' slots (the live count: RigidPairsView::lists)
  const WallsView* walls = nullptr;
};
// The pairs' motion bounds (and stored poses) as the rows kernel's first `blocks` blocks, each row forming its pair's
// pose itself (backend.cuda.poses = "rows", the fused step: no pose kernel; the scatter then clears the pair
// accumulators). blocks 0: the rows read the pose kernel's poses.
struct RowPoses {
  int blocks = 0;
  double radius = 0;  // (the skins: RigidPairsView::lists)
  RigidStatus* st = nullptr;
  Mat3* rot_copy = nullptr;  // backend.cuda.scatter = "finish": the pose blocks copy the rotations here (PlatePairsView)
};
void launch_rigid_rows(const RigidRowsView& rv, const RigidPairsView& pv, const PlateletsView& p,
                       const TemplateView& t, const LawTable& law, const AccView& acc, bool fixed, bool energy,
                       LawForm form, bool prefetch, cudaStream_t s, bool overlap, const RowWalls& walls = {},
                       const RowPoses& poses = {});
// The pose blocks a RowPoses of n pairs needs (256 threads each).
int row_pose_blocks(int n_pairs);
// backend.cuda.rows = "entries": flattens the rows' partners into entry_row / entry_b (entry_offset: the rows'
// exclusive scan of their partner counts, rows_count scratch for it), then evaluates one entry per thread.
void launch_row_counts(const RigidRowsView& rv, int* counts, cudaStream_t s);
void launch_fill_entries(const RigidRowsView& rv, const int* entry_offset, cudaStream_t s);
void launch_rigid_entries(const RigidRowsView& rv, const RigidPairsView& pv, const PlateletsView& p,
                          const TemplateView& t, const LawTable& law, const AccView& acc, bool fixed, bool energy,
                          LawForm form, cudaStream_t s);
// backend.cuda.row_order = "count": each pair's rows sorted by descending partner count (keys, then a stable sort
// of the permutation by the low row_order_key_bits(n_pairs) bits, then the gather into a second pair of arrays).
// With mask (pruned rows), the count is that of the partners within the inner skin.
void launch_row_order_keys(const RigidRowsView& rv, unsigned long long* keys, int* order, cudaStream_t s,
                           const unsigned long long* mask);
void launch_gather_rows(const RigidRowsView& in, const int* order, const RigidRowsView& out, cudaStream_t s);
int row_order_key_bits(int n_pairs);
// Pruned rows (backend.cuda.prune, the rigid path's two-level list): from the rows of the last rebuild (cutoff +
// skin), the rows and partners within cutoff + inner skin at the current poses, in the same order (a row keeps its
// partners' order, so its sum and every fixed-mode force are bit for bit those of the full rows), into `inner`,
// whose live row count stays on the device (the step graphs need no update). prune_pose sets the pairs' poses and
// prune references; mask/flag/pos are per-row scratch (bit e of mask: partner e kept); counters[0] += kept
// partners, counters[1] = kept rows.
void launch_prune_pose(const RigidPairsView& pv, const PlateletsView& p, cudaStream_t s);
void launch_prune_mask(const RigidRowsView& rows, const RigidPairsView& pv, const TemplateView& t,
                       double reach_extra, unsigned long long* mask, int* flag, unsigned long long* counters,
                       cudaStream_t s);
void launch_prune_write(const RigidRowsView& rows, const unsigned long long* mask, const int* flag, const int* pos,
                        const RigidRowsView& inner, int* live, unsigned long long* counters, cudaStream_t s);
// clear: each pair's accumulator cleared after it is read (needed when the rows kernel forms the poses).
void launch_rigid_scatter(const RigidPairsView& pv, const PlateletsView& p, const AccView& acc, bool fixed,
                          RigidStatus* st, cudaStream_t s, bool overlap, bool clear = false);
// stiffness: the per-item sums of launch_wall_stiffness (n_stiffness of them, added in item order into the tail's
// wall_stiffness), or nullptr with n_stiffness 0 (0 there).
void launch_pack_mirror(const PlateletsView& p, const double* wall_now, const double* wall_sum,
                        const unsigned long long* counters, const RigidStatus* st, HostMirrorRow* rows,
                        HostMirrorTail* tail, const double* stiffness, int n_stiffness, cudaStream_t s);
// The platen stiffness of the servo (Backend::wall_stiffness) over wall items [first, first + n), all of one wall:
// per item the law's stiffening -dF/dr summed over its spheres within the cutoff, into per_item[0, n).
void launch_wall_stiffness(const int2* items, int first, int n, const PlateletsView& p, const TemplateView& t,
                           const WallsView* walls, const LawTable& law, double* per_item, cudaStream_t s);
void launch_batch_begin(const PlateletsView& p, const Snapshot& snap, const WallsView* walls, const double* wall_sum,
                        RigidStatus* st, cudaStream_t s);
void launch_batch_restore(const PlateletsView& p, const Snapshot& snap, WallsView* walls, double* wall_sum,
                          cudaStream_t s);

}  // namespace claydem::cuda
