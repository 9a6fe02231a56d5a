// The rigid path of the CUDA backend: platelet-pair lists of template sphere pairs, evaluated from the relative
// pose of the two platelets (claydem/rigid_pairs.hpp), so a step forms no sphere world position and touches
// only platelets, interacting platelet pairs and their listed sphere pairs.
//
// rebuild: broad pairs — one block per platelet, threads over the others and their periodic images within
//   bounding reach (O(N^2) centre distances), pairs appended with an atomic counter and then sorted by stable ids
//   and image (CUB), so the list is a function of the positions; narrow phase — one warp per platelet pair, lanes over the template spheres a of i: a is placed
//   in j's body frame, and the spheres of j's template variant in the 3 x 3 in-plane cells around it (a cell
//   grid over each template variant, built once) are tested against cutoff + skin; each row (pair, a) keeps its
//   partners b in ascending order. Two passes: count (rows per pair, longest row) and fill (rows at the
//   scanned offsets, partners column-major: entry e of row r at nbr[e * rows + r], so a warp's loads coalesce).
// step: kick + drift (centre displacement bound) → relative poses of all broad pairs (relative-motion bound) →
//   rows: one thread per row sums its partners' forces in i's frame in ascending b order, converts the row sum
//   to fixed point (fixed mode) and the lanes of a warp that share a pair reduce before one atomic per value
//   into the pair's accumulator → scatter: one thread per pair turns the pair sums into world-frame force and
//   torques on both platelets (torque on j from the exact identity of rigid_pairs.hpp) → walls → finish + kick.
//   backend.cuda.scatter = "finish" (the fused step's default): no scatter kernel; the finish kernel's blocks form the
//   same per-pair values for each of their platelets and add them (k_rigid_gather_finish).
//   Fixed mode: every row sum is an integer, every pair sum an integer sum, every platelet sum an integer sum
//   of deterministic per-pair values: bitwise independent of row order, pair order and atomic order.
// validity: the kernels record the largest relative-motion bound over pairs and the largest centre
//   displacement (for pairs not yet listed) since the rebuild, and flag a violation when either reaches the
//   limit (skin; skin/2); the host rebuilds ahead of that from the two maxima and replays a batch in which a
//   violation happened (cuda_backend.cu).

#include <algorithm>
#include <stdexcept>
#include <type_traits>

#include "claydem/rigid_pairs.hpp"
#include "cuda_check.hpp"
#include "grid_dependency.cuh"
#include "kernels.hpp"
#include "rigid_kernels.hpp"
#include "step_parts.cuh"
#include "warp_reduce.cuh"

namespace claydem::cuda {

namespace {

inline int blocks(long long n, int t) { return static_cast<int>((n + t - 1) / t); }

__device__ __forceinline__ Vec3 xyz(const double4_32a& a) { return Vec3{a.x, a.y, a.z}; }

// --- rebuild -----------------------------------------------------------------------------------------------

// Periodic axes: every image of q within reach is its own pair (short periods — a stack of a few platelets — put
// several images of one partner, and images of the platelet itself, within reach). Each unordered pair once:
// (i, q, s) with id_i < id_q, and for q = i only the images with s lexicographically positive.
__global__ void k_broad_pairs(PlateletsView p, const int* ids, unsigned long long id_span, BoxView box, double reach,
                              int cap, int2* ij, Vec3* shift, unsigned long long* keys, int* vals, unsigned* count) {
  const int i = blockIdx.x;
  const Vec3 xi = p.pos[i];
  const int idi = ids[i];
  const double reach2 = reach * reach;
  int lo[3], hi[3];
  for (int q = threadIdx.x; q < p.n; q += blockDim.x) {
    if (ids[q] < idi) continue;
    const Vec3 d0 = p.pos[q] - xi;
    const double dv[3] = {d0.x, d0.y, d0.z};
    for (int a = 0; a < 3; ++a) {
      if (box.periodic[a]) {  // the images k with |d + k L| < reach
        lo[a] = static_cast<int>(ceil((-reach - dv[a]) * box.inv_len[a]));
        hi[a] = static_cast<int>(floor((reach - dv[a]) * box.inv_len[a]));
      } else {
        lo[a] = hi[a] = 0;
      }
    }
    for (int kx = lo[0]; kx <= hi[0]; ++kx)
      for (int ky = lo[1]; ky <= hi[1]; ++ky)
        for (int kz = lo[2]; kz <= hi[2]; ++kz) {
          if (q == i) {  // self-images: s > 0 lexicographically
            if (kx < 0 || (kx == 0 && (ky < 0 || (ky == 0 && kz <= 0)))) continue;
          }
          const Vec3 sh{kx * box.len[0], ky * box.len[1], kz * box.len[2]};
          const Vec3 d = d0 + sh;
          if (dot(d, d) >= reach2) continue;
          const unsigned slot = atomicAdd(count, 1u);
          if (slot >= static_cast<unsigned>(cap)) continue;
          ij[slot] = make_int2(i, q);
          shift[slot] = sh;
          const unsigned code = static_cast<unsigned>((kx + 16) & 31) << 10 | static_cast<unsigned>((ky + 16) & 31) << 5 |
                                static_cast<unsigned>((kz + 16) & 31);
          // (idi, idj, image) in 15 + pair_key_bits(id_span) bits: the sort passes only the digits the ids use.
          keys[slot] = (static_cast<unsigned long long>(idi) * id_span + static_cast<unsigned long long>(ids[q]))
                           << kPairImageBits | code;
          vals[slot] = static_cast<int>(slot);
        }
  }
}

__global__ void k_gather_pairs(const int* order, int n, const int2* ij_in, const Vec3* shift_in, int2* ij,
                               Vec3* shift) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= n) return;
  ij[k] = ij_in[order[k]];
  shift[k] = shift_in[order[k]];
}

constexpr int kMaxRow = 48;  // partners of one sphere a within cutoff + skin; far beyond any packing
constexpr int kRowCountBits = 6;  // kMaxRow < 2^6: a row's count in the low bits of its order key

// One warp per (pair, chunk of a warp's width of i's spheres), chunk w % n_chunks of pair w / n_chunks: a pair's
// chunks were one warp's serial loop until session 21, whose 26 dependent passes over a few thousand pairs took
// ~0.4-0.5 ms a rebuild pass of reduced B's early settle (ncu, H100). Count: chunk_rows[w] = the chunk's rows with a
// partner, pair_rows[pair] += the same (zeroed before), counters [0] longest row, [1] entries, [2] rows that
// overflowed kMaxRow. Fill: writes the chunk's rows and partners at chunk_offset[w] (the exclusive scan of
// chunk_rows), so a pair's rows stay in ascending a, as in the single-warp form. With a stash (NarrowStash), the count
// also keeps the rows, and k_narrow_place puts them where the fill would have written them.
static_assert(kMaxRow == kNarrowMaxRow, "a stash is at most a row's every partner wide");
template <bool Fill>
__global__ void k_narrow(RigidPairsView pv, PlateletsView p, TemplateView t, TemplateGridView g, double reach_extra,
                         int n_chunks, int* pair_rows, int* chunk_rows, const int* chunk_offset, RigidRowsView out,
                         unsigned long long* counters, NarrowStash stash) {
  const long long w = (static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x) / kWarpSize;
  const int lane = lane_id();
  if (w >= static_cast<long long>(pv.n) * n_chunks) return;  // whole warps leave together
  const int pair = static_cast<int>(w / n_chunks), chunk = static_cast<int>(w % n_chunks);
  const int2 ij = pv.ij[pair];
  const int i = ij.x, j = ij.y;
  const RelPose P = relative_pose(p.rot[i], p.rot[j], p.pos[j] + pv.shift[pair] - p.pos[i]);
  if (!Fill && chunk == 0 && lane == 0) {
    pv.ref_q[pair] = relative_quat(p.quat[i], p.quat[j]);
    pv.ref_t[pair] = P.t;
  }
  const double4_32a* oi = t.off4 + p.offset_base[i];
  const double4_32a* oj = t.off4 + p.offset_base[j];
  const int vj = p.offset_base[j] / t.n;
  const int* gstart = g.start + static_cast<size_t>(vj) * (g.nx * g.ny + 1);
  const unsigned short* gidx = g.idx + static_cast<size_t>(vj) * t.n;
  int running = Fill ? chunk_offset[w] : 0;
  unsigned longest = 0, entries = 0, overflow = 0;
  {
    const int a = chunk * kWarpSize + lane;
    unsigned short list[kMaxRow];
    int cnt = 0;
    if (a < t.n) {
      const double4_32a A = oi[a];
      const Vec3 oa = xyz(A);
      const double ra = fabs(A.w);
      const Vec3 u = transpose_mul(P.R, oa - P.t);  // a in j's body frame
      if (fabs(u.z) < g.zc + ra + t.max_radius + reach_extra) {
        const int cx = static_cast<int>(floor((u.x - g.origin[0]) / g.cell));
        const int cy = static_cast<int>(floor((u.y - g.origin[1]) / g.cell));
        for (int y = max(cy - 1, 0); y <= min(cy + 1, g.ny - 1); ++y)
          for (int x = max(cx - 1, 0); x <= min(cx + 1, g.nx - 1); ++x) {
            const int c = y * g.nx + x;
            for (int k = gstart[c]; k < gstart[c + 1]; ++k) {
              const int b = gidx[k];
              const double4_32a B = oj[b];
              Vec3 lever;
              const Vec3 d = pair_separation(P, oa, xyz(B), lever);
              const double lim = ra + fabs(B.w) + reach_extra;
              if (dot(d, d) >= lim * lim) continue;
              if (cnt < kMaxRow) {
                int e = cnt++;  // insertion in ascending b
                while (e > 0 && list[e - 1] > b) {
                  list[e] = list[e - 1];
                  --e;
                }
                list[e] = static_cast<unsigned short>(b);
              } else {
                ++overflow;
              }
            }
          }
      }
    }
    const LaneMask has = warp_ballot(cnt > 0);
    const int rank = lane_popc(has & ((LaneMask(1) << lane) - 1));
    if (Fill && cnt > 0) {
      const int r = running + rank;
      out.row[r] = make_int4(pair, p.offset_base[i] + a, p.offset_base[j], cnt);
      for (int e = 0; e < cnt; ++e) out.nbr[static_cast<size_t>(e) * out.n + r] = list[e];
    }
    if (!Fill && has && stash.row) {  // (warp-uniform) room for the chunk's rows, one atomic a warp
      unsigned long long base = 0;
      if (lane == 0) base = atomicAdd(&counters[3], static_cast<unsigned long long>(lane_popc(has)));
      base = warp_shfl(base, 0);
      if (cnt > stash.width) {
        atomicAdd(&counters[4], 1ull);  // (rare: the stash is sized by the longest row it has seen)
      } else if (cnt > 0 && base + lane_popc(has) <= static_cast<unsigned long long>(stash.cap)) {
        const int st = static_cast<int>(base) + rank;
        stash.row[st] = make_int4(pair, p.offset_base[i] + a, p.offset_base[j], cnt);
        for (int e = 0; e < cnt; ++e) stash.nbr[static_cast<size_t>(e) * stash.cap + st] = list[e];
        stash.slot[st] = make_int2(static_cast<int>(w), rank);
      }
    }
    running += lane_popc(has);
    longest = max(longest, static_cast<unsigned>(cnt));
    entries += cnt;
  }
  if (!Fill) {
    longest = warp_reduce_max(longest);
    entries = warp_reduce_add(entries);
    overflow = warp_reduce_add(overflow);
    if (lane == 0) {
      chunk_rows[w] = running;
      if (running) {  // (a far pair's chunks mostly have no row: no atomics for them)
        atomicAdd(&pair_rows[pair], running);
        atomicMax(&counters[0], static_cast<unsigned long long>(longest));
        atomicAdd(&counters[1], static_cast<unsigned long long>(entries));
      }
      if (overflow) atomicAdd(&counters[2], static_cast<unsigned long long>(overflow));
    }
  }
}

// Stashed row s at chunk_offset[its chunk] + its rank in the chunk: the place and the partners the fill pass gives it.
__global__ void k_narrow_place(NarrowStash stash, int n, const int* chunk_offset, RigidRowsView out) {
  const int s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= n) return;
  const int2 sl = stash.slot[s];
  const int r = chunk_offset[sl.x] + sl.y;
  const int4 h = stash.row[s];
  out.row[r] = h;
  for (int e = 0; e < h.w; ++e)
    out.nbr[static_cast<size_t>(e) * out.n + r] = stash.nbr[static_cast<size_t>(e) * stash.cap + s];
}

// --- step --------------------------------------------------------------------------------------------------

__global__ void k_rigid_kick_drift(PlateletsView p, TemplateView t, Dynamics dyn, const StepLists* lists,
                                   WallsView* walls, AccView acc, RigidStatus* st) {
  wait_for_prior_kernel();  // (the first kernel of a batch: launched without overlap, so this returns at once)
  allow_next_kernel();
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  // The thread after the last platelet's moves the platens: their dependent loads then run beside the platelets'
  // rotations instead of before platelet 0's.
  if (i == p.n) move_platens(walls, dyn, acc);
  const double moved = i < p.n ? rigid_kick_drift_platelet(i, p, t, dyn, st) : 0.0;
  record_centre_bound(moved, lists->half_pair_skin, st);
}

// The fused step's per-platelet kernel: step n's finish (accumulators -> forces, second half kick) and step
// n + 1's kick + drift, the same parts in the same order as k_finish followed by k_rigid_kick_drift. Threads past
// the platelets: the wall values (finish) and, on the first of them, the out-of-range check of step n before the
// platens move and the counters clear for step n + 1.
template <bool Fixed>
__global__ void k_rigid_finish_kick_drift(PlateletsView p, TemplateView t, AccView acc, int n_walls, Dynamics dyn,
                                          const StepLists* lists, double* wall_now, double* wall_sum, WallsView* walls,
                                          RigidStatus* st) {
  wait_for_prior_kernel();  // the scatter's sums (overlap: grid_dependency.cuh)
  allow_next_kernel();
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  double moved = 0;
  if (i < p.n) {
    finish_platelet<Fixed>(i, p, t, acc, true, dyn, true, st);
    moved = rigid_kick_drift_platelet(i, p, t, dyn, st);
  } else {
    const int k = i - p.n;
    if (k < n_walls * kWallStride) finish_wall_value<Fixed>(k, acc, wall_now, wall_sum, true, true);
    if (k == 0) {
      if (Fixed && acc.counters[3]) st->out_of_range = 1;
      move_platens(walls, dyn, acc);
    }
  }
  record_centre_bound(moved, lists->half_pair_skin, st);
}

// Pair k's sums as the rows kernel left them (fixed-point integers or doubles), as doubles: read by the scatter kernel
// and by the gathering finish alike.
template <bool Fixed>
__device__ __forceinline__ void load_pair_sums(const void* acc, int k, double (&s)[7]) {
  if (Fixed) {
    const long long* a = static_cast<const long long*>(acc) + static_cast<size_t>(k) * kPairStride;
    for (int c = 0; c < 7; ++c) s[c] = a[c] * kFixedInv;
  } else {
    const double* a = static_cast<const double*>(acc) + static_cast<size_t>(k) * kPairStride;
    for (int c = 0; c < 7; ++c) s[c] = a[c];
  }
}

// Pair sums s (force and torque about i's centre in i's frame, contact sum) as world-frame values for the pair's
// first platelet i (first) or its second platelet j: minus the force, and the torque about j's centre from the exact
// identity of rigid_pairs.hpp with the pair's relative translation (pose, read only for j). The scatter kernel forms
// both platelets' values here, the gathering finish its platelet's.
__device__ __forceinline__ void platelet_pair_values(const double (&s)[7], const Mat3& Ri, bool first,
                                                     const RelPose* pose, double (&v)[7]) {
  const Vec3 F{s[0], s[1], s[2]}, tau{s[3], s[4], s[5]};
  const Vec3 Fw = Ri * F;
  const Vec3 tq = first ? Ri * tau : Ri * partner_torque(tau, F, pose->t);
  v[0] = first ? Fw.x : -Fw.x;
  v[1] = first ? Fw.y : -Fw.y;
  v[2] = first ? Fw.z : -Fw.z;
  v[3] = tq.x; v[4] = tq.y; v[5] = tq.z; v[6] = s[6];
}

// --- the finish that gathers the pair sums (backend.cuda.scatter = "finish") -------------------------------------

// A block finishes kGatherPlatelets platelets: its threads take their pairs' entries (one round for up to
// kGatherThreads of them), the lanes of a warp holding one platelet's entries add them (peer_reduce: a platelet's
// entries are contiguous, so a warp holds a few platelets) and each group's leader adds them into the platelet's
// sums in shared memory (integer sums are order-free); then the first warp finishes the platelets, one a lane, as
// k_rigid_finish_kick_drift's threads do. Measured first on an H200 (session 23): one warp a platelet whose lane 0
// finished it made the dilute bench 0.0238 -> 0.0329 ms (a lone lane's finish costs a whole warp's issue, for each of
// 3628 platelets); one shared-memory atomic an entry saved reduced D's loading nothing (0.630 against 0.635 ms of GPU
// time a batch).
constexpr int kGatherPlatelets = kWarpSize;
constexpr int kGatherThreads = 512;

// Platelet entry `code` (pair k = code / 2, the platelet its first when code is even): the scatter's world-frame
// values of the pair for that platelet, from the same expressions, so the same integers in fixed mode, added to the
// lane's sums; range as the scatter sets out_of_range. The first platelet's lane clears the pair in the other buffer.
template <bool Fixed>
__device__ __forceinline__ void gather_pair(int code, const Mat3& Ri, const PlatePairsView& g, const RigidPairsView& pv,
                                            GatheredWord<Fixed> (&sum)[7], bool& range) {
  const int k = code >> 1;
  const bool first = (code & 1) == 0;
  double s[7];
  load_pair_sums<Fixed>(g.sums, k, s);
  if (first) {
    unsigned long long* z = static_cast<unsigned long long*>(g.clear) + static_cast<size_t>(k) * kPairStride;
#pragma unroll
    for (int c = 0; c < kPairStride; ++c) z[c] = 0;
  }
  if (s[6] == 0.0) return;  // no sphere pair of this platelet pair within the cutoff
  double v[7];
  platelet_pair_values(s, Ri, first, pv.pose + k, v);
  if (Fixed) {
    range |= s[6] < 0;
    for (int c = 0; c < 7; ++c) {
      range |= !(fabs(v[c]) < kFixedLimit);
      sum[c] += static_cast<GatheredWord<Fixed>>(static_cast<unsigned long long>(to_fixed(v[c])));
    }
  } else {
    for (int c = 0; c < 7; ++c) sum[c] += static_cast<GatheredWord<Fixed>>(v[c]);
  }
}

// The fused step's finish without a scatter kernel: each block's threads gather its platelets' pair values and its
// first warp finishes them (the accumulators hold the wall items' sums), then (KickDrift) runs step n + 1's kick +
// drift, as k_rigid_finish_kick_drift; without KickDrift it is the batch's last finish, as k_finish. In fixed mode the
// integers are those the scatter's atomics add, so the trajectory is the scatter's bit for bit. The block after the
// platelets' takes the wall values, as the threads after them do in k_rigid_finish_kick_drift.
template <bool Fixed, bool KickDrift>
__global__ void __launch_bounds__(kGatherThreads) k_rigid_gather_finish(PlatePairsView g, RigidPairsView pv,
                                                                         PlateletsView p, TemplateView t, AccView acc,
                                                                         int n_walls, Dynamics dyn,
                                                                         double* wall_now, double* wall_sum,
                                                                         WallsView* walls, RigidStatus* st) {
  const int first_platelet = static_cast<int>(blockIdx.x) * kGatherPlatelets;
  if (first_platelet >= p.n) {  // the wall values' block (block-uniform)
    wait_for_prior_kernel();
    allow_next_kernel();
    const int k = static_cast<int>(threadIdx.x);
    if (k < n_walls * kWallStride) finish_wall_value<Fixed>(k, acc, wall_now, wall_sum, true, true);
    if (k == 0) {
      if (Fixed && acc.counters[3]) st->out_of_range = 1;
      if (KickDrift) move_platens(walls, dyn, acc);
    }
    return;
  }
  __shared__ GatheredWord<Fixed> sums[kGatherPlatelets][7];
  for (int c = static_cast<int>(threadIdx.x); c < kGatherPlatelets * 7; c += kGatherThreads) (&sums[0][0])[c] = 0;
  // Before the wait: the first round of entries and their pairs, which no kernel of a batch writes. The rotations of
  // the pairs' first platelets come from the pose blocks' copy (g.rot), not p.rot: this kernel's own kick + drift
  // overwrites p.rot while other blocks still gather.
  const int begin = g.offset[first_platelet], end = g.offset[min(first_platelet + kGatherPlatelets, p.n)];
  int e = begin + static_cast<int>(threadIdx.x);
  int code = 0;
  int2 ij = make_int2(0, 0);
  if (e < end) {
    code = g.entry[e];
    ij = pv.ij[code >> 1];
  }
  __syncthreads();  // the sums cleared
  wait_for_prior_kernel();  // the rows' pair sums and poses, the wall items' sums, the rotations' copy
  allow_next_kernel();
  bool range = false;
  for (int round = begin; round < end; round += kGatherThreads) {  // block-uniform: every lane reaches peer_reduce
    GatheredWord<Fixed> v[7] = {0, 0, 0, 0, 0, 0, 0};
    int key = -1;
    if (e < end) {
      key = ((code & 1) ? ij.y : ij.x) - first_platelet;
      gather_pair<Fixed>(code, g.rot[ij.x], g, pv, v, range);
    }
    bool leader;
    peer_reduce(key, v, leader);
    if (leader && key >= 0)
      for (int c = 0; c < 7; ++c)
        if (v[c] != 0) atomicAdd(&sums[key][c], v[c]);
    e += kGatherThreads;
    if (e < end) {
      code = g.entry[e];
      ij = pv.ij[code >> 1];
    }
  }
  if (Fixed && range) st->out_of_range = 1;
  __syncthreads();  // the sums complete
  if (threadIdx.x >= kWarpSize) return;
  const int i = first_platelet + static_cast<int>(threadIdx.x);
  double moved = 0;
  if (i < p.n) {
    finish_platelet<Fixed>(i, p, t, acc, true, dyn, true, st, sums[threadIdx.x]);
    if (KickDrift) moved = rigid_kick_drift_platelet(i, p, t, dyn, st);
  }
  if (KickDrift) record_centre_bound(moved, pv.lists->half_pair_skin, st);
}

__global__ void k_rigid_pose(RigidPairsView pv, PlateletsView p, double radius, RigidStatus* st) {
  pose_thread(pv, p, radius, st);
}

// The drifted platelets' rotations copied by the pose blocks' threads (backend.cuda.scatter = "finish": PlatePairsView).
__device__ __forceinline__ void copy_rotations(const PlateletsView& p, Mat3* to, int pose_blocks) {
  for (int i = static_cast<int>(blockIdx.x * blockDim.x + threadIdx.x); i < p.n; i += pose_blocks * kWallThreads)
    to[i] = p.rot[i];
}

// The fused step's pose kernel: the relative poses (the first pose_blocks blocks) beside the wall items (one
// block each after them); both need only the drifted platelets, and a separate wall kernel waited for the pairs'
// scatter (on a forked graph branch it cost more than it saved: session 13). Block-uniform branch.
template <bool Fixed>
__global__ void __launch_bounds__(kWallThreads, 3) k_rigid_pose_walls(RigidPairsView pv, PlateletsView p, double radius,
                                                                   RigidStatus* st, int pose_blocks,
                                                                   const int2* items, TemplateView t,
                                                                   const WallsView* walls, LawTable law, AccView acc,
                                                                   Mat3* rot_copy) {
  wait_for_prior_kernel();  // the drifted platelets and platens
  allow_next_kernel();
  if (static_cast<int>(blockIdx.x) < pose_blocks) {
    pose_thread(pv, p, radius, st);
    if (rot_copy) copy_rotations(p, rot_copy, pose_blocks);
    return;
  }
  const int item = static_cast<int>(blockIdx.x) - pose_blocks;  // (block-uniform) the grid covers the items' slots
  if (item < pv.lists->n_wall_items) wall_item_forces<Fixed, false>(item, items, p, t, walls, law, acc);
}

// One row's partner contribution (template pair a-b), added to the row sums in the caller's order.
template <bool Energy, int Law>
__device__ __forceinline__ void add_partner(const RelPose& P, const Vec3& oa, double ra, int ka, const double4_32a& B,
                                            const LawTable& law, Vec3& G, double& fs, unsigned& hits,
                                            unsigned& clamped, double& energy) {
  Vec3 lever;
  const Vec3 d = pair_separation(P, oa, xyz(B), lever);
  const double rb = fabs(B.w);
  const int cls = pair_class(ka, B.w < 0 ? kEdge : kFace);
  const LawCoeffs c = law.pair_coeffs(cls);
  Vec3 g;
  double fa;
  bool cl;
  if (!sphere_pair_force<Law>(d, ra, rb, c, law.shape, g, fa, cl)) return;
  ++hits;
  clamped += cl;
  G += g;
  fs += fa;
  if (Energy) energy += law_energy(c, law.shape, sqrt(dot(d, d)) - ra - rb);
}

// The row sums of one thread (a's lever arm oa) into the seven accumulator values: in fixed mode the force
// rounded first and the torque from the rounded force, so both are deterministic functions of the summed pairs.
template <bool Fixed, class Acc>
__device__ __forceinline__ void row_values(const Vec3& G, double fs, const Vec3& oa, Acc (&v)[7]) {
  if (Fixed) {
    v[0] = to_fixed(G.x); v[1] = to_fixed(G.y); v[2] = to_fixed(G.z);
    const Vec3 Gr{v[0] * kFixedInv, v[1] * kFixedInv, v[2] * kFixedInv};
    const Vec3 tq = cross(oa, Gr);
    v[3] = to_fixed(tq.x); v[4] = to_fixed(tq.y); v[5] = to_fixed(tq.z); v[6] = to_fixed(fs);
  } else {
    const Vec3 tq = cross(oa, G);
    v[0] = G.x; v[1] = G.y; v[2] = G.z; v[3] = tq.x; v[4] = tq.y; v[5] = tq.z; v[6] = fs;
  }
}

// Prefetch: the partner loop loads the next partner's template record (and the index after it) before it
// evaluates the current one, so a row's memory latency overlaps its arithmetic; the sums are the same, in the
// same order. More registers per thread, hence fewer resident blocks (2 of 256 per SM). The plain kernel is held to
// 64 registers (4 blocks per SM; 80 unbounded, 3 blocks, spilling nothing; at 64 it spills 64 bytes): a reduced
// sediment's ~127 000 rows were 1.26 waves of 3 blocks per SM on an H100 (ncu, session 12) and fit one wave of 4.
// Loop: kLoopPlain / kLoopPrefetch over the column-major partners, or kLoopChunks over the pruned list's chunks
// (one kernel per loop: the three loops in one kernel spilled at 64 registers).
constexpr int kLoopPlain = 0, kLoopPrefetch = 1, kLoopChunks = 2;
//
// Wall items (backend.cuda.walls = "rows", the fused step): one block each after the rows' rows_blocks, so the walls
// run beside the rows instead of before them in the pose kernel, whose last block the rows waited for. They need
// only the drifted platelets and platens, and add to the platelets' accumulators, which only the finish reads; the
// integer sums are order-free, so the fixed-mode forces are those of the split step to the bit. Block-uniform branch,
// compiled only into the Walls instances, so the rows kernel without walls (dense, the energy evaluations) is the
// code it was.
//
// OwnPose (backend.cuda.poses = "rows", the fused step, with the walls): the pose kernel goes. Each row forms its
// pair's relative pose from the drifted platelets (pair_pose_now, the pose kernel's expression; a warp's rows are one
// or two pairs, so its loads are broadcasts), and the pairs' motion bounds (with the pose stored for the scatter)
// are the first pose_blocks blocks, beside the rows; the scatter clears the pair accumulators after reading them.
// Block order: poses, rows, walls. The Walls instances are held to 3 blocks an SM (80 registers) instead of 4 (64):
// at 64 they spilled 144-272 bytes a thread (ptxas; at 80, 36-56). At 3, reduced D's loading ran 3.1-3.4 % more steps a
// second with the scatter kernel (session 23: H200 call 3, H100 call 4) and 4.9 % more with the gathered finish, and
// reduced B's settle took 64.1 s against 69.3 (H100, call 5; bench/NOTES.md, session 23).
template <bool Fixed, bool Energy, int Law, int Loop, bool Walls, bool OwnPose>
__global__ void __launch_bounds__(256, Loop == kLoopPrefetch ? 2 : (Walls ? 3 : 4)) k_rigid_rows(RigidRowsView rv, RigidPairsView pv,
                                                                   PlateletsView p, TemplateView t, LawTable law,
                                                                   AccView acc, int rows_blocks, const int2* items,
                                                                   const WallsView* walls, RowPoses poses) {
  static_assert(kWallThreads == 256, "a wall item's block is a rows block");
  static_assert(!OwnPose || Walls, "the pose blocks come only with the fused step's walls instance");
  const int pose_blocks = OwnPose ? poses.blocks : 0;
  if (OwnPose && static_cast<int>(blockIdx.x) < pose_blocks) {
    wait_for_prior_kernel();  // the drifted platelets
    allow_next_kernel();
    pose_thread<false>(pv, p, poses.radius, poses.st);
    if (poses.rot_copy) copy_rotations(p, poses.rot_copy, pose_blocks);
    return;
  }
  const int block = static_cast<int>(blockIdx.x) - pose_blocks;
  if (Walls && block >= rows_blocks) {
    wait_for_prior_kernel();  // the drifted platelets and platens
    allow_next_kernel();
    const int item = block - rows_blocks;  // (block-uniform) the grid covers the items' slots
    if (item < pv.lists->n_wall_items) wall_item_forces<Fixed, false, true>(item, items, p, t, walls, law, acc);
    return;
  }
  // Pruned rows: the grid covers the list's capacity and the live count is read here, so a prune changes no
  // launch; blocks wholly past it leave at once (block-uniform, before any warp collective). The row and a's
  // record are the lists' and the template's, which no kernel of a batch writes: with overlap they are loaded
  // while the pose kernel still runs, and only the pose waits for it.
  const int live = rv.live ? *rv.live : rv.n;
  // Blocks wholly past the live rows (the grid covers the rows' slots, up to 1/16 more than the most rows a rebuild
  // has had) leave before the wait, so that they free their SM slots at once instead of after the prior kernel.
  if (block * static_cast<int>(blockDim.x) >= live) return;
  const int r = block * static_cast<int>(blockDim.x) + static_cast<int>(threadIdx.x);
  int4 h = make_int4(0, 0, 0, 0);  // pair, template record of a, first record of j's variant, partners
  double4_32a A{};
  int2 ij = make_int2(0, 0);  // OwnPose: the pair's platelets and periodic shift, which no kernel of a batch writes
  Vec3 shift{0, 0, 0};
  if (r < live) {
    h = rv.row[r];
    A = t.off4[h.y];
    if (OwnPose) {
      ij = pv.ij[h.x];
      shift = pv.shift[h.x];
    }
  }
  wait_for_prior_kernel();
  allow_next_kernel();
  using Acc = typename std::conditional<Fixed, long long, double>::type;
  Acc v[7] = {0, 0, 0, 0, 0, 0, 0};
  unsigned hits = 0, clamped = 0;
  double energy = 0;
  int key = -1;
  if (r < live) {
    const int pair = h.x, cnt = h.w;
    key = pair;
    const RelPose P = OwnPose ? pair_pose_now(ij, shift, p) : pv.pose[pair];
    const Vec3 oa = xyz(A);
    const double ra = fabs(A.w);
    const int ka = A.w < 0 ? kEdge : kFace;
    const double4_32a* oj = t.off4 + h.z;
    Vec3 G{0, 0, 0};
    double fs = 0;
    const unsigned short* nbr = Loop == kLoopChunks ? nullptr : rv.nbr + r;  // the pruned list has chunks instead
    const size_t stride = static_cast<size_t>(rv.n);
    if (Loop == kLoopChunks) {  // pruned rows: eight partners per 16-byte load, in the same order
      for (int c0 = 0; c0 < cnt; c0 += kChunkPartners) {
        const uint4 q = rv.chunk[(c0 / kChunkPartners) * stride + r];
        unsigned long long lo = q.x | static_cast<unsigned long long>(q.y) << 32,
                           hi = q.z | static_cast<unsigned long long>(q.w) << 32;
        const int end = min(cnt - c0, kChunkPartners);
        for (int k = 0; k < end; ++k) {  // the chunk's indices shift down 16 bits a partner
          const unsigned b = static_cast<unsigned>(lo) & 0xffffu;
          lo = lo >> 16 | hi << 48;
          hi >>= 16;
          add_partner<Energy, Law>(P, oa, ra, ka, oj[b], law, G, fs, hits, clamped, energy);
        }
      }
    } else if (Loop == kLoopPrefetch) {
      double4_32a next = oj[cnt > 0 ? nbr[0] : 0];
      int after = cnt > 1 ? nbr[stride] : 0;
      for (int e = 0; e < cnt; ++e) {
        const double4_32a B = next;
        if (e + 1 < cnt) next = oj[after];
        if (e + 2 < cnt) after = nbr[(e + 2) * stride];
        add_partner<Energy, Law>(P, oa, ra, ka, B, law, G, fs, hits, clamped, energy);
      }
    } else {
      for (int e = 0; e < cnt; ++e)
        add_partner<Energy, Law>(P, oa, ra, ka, oj[nbr[e * stride]], law, G, fs, hits, clamped, energy);
    }
    row_values<Fixed>(G, fs, oa, v);
  }
  commit_warp_sums<Fixed, Energy>(key, v, pv.acc, kPairStride, hits, clamped, energy, acc);
}

// Row order (backend.cuda.row_order = "count"): the sort key of row r, its pair then its partner count descending
// (a stable sort keeps ascending a among equal counts), and the identity permutation to sort beside it.
__global__ void k_row_order_keys(RigidRowsView rv, unsigned long long* keys, int* order,
                                 const unsigned long long* mask) {
  const int r = blockIdx.x * blockDim.x + threadIdx.x;
  if (r >= rv.n) return;
  const int4 h = rv.row[r];
  const int count = mask ? __popcll(mask[r]) : h.w;
  keys[r] = static_cast<unsigned long long>(h.x) << kRowCountBits | static_cast<unsigned>(kMaxRow - count);
  order[r] = r;
}

// --- pruned rows ---------------------------------------------------------------------------------------------
static_assert(kMaxRow <= 64, "a row's kept partners are a 64-bit mask");

// Pair k's relative pose now, which is also its prune reference (the inner bound restarts from it).
__global__ void k_prune_pose(RigidPairsView pv, PlateletsView p) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= pv.n) return;
  const int2 ij = pv.ij[k];
  const RelPose P = relative_pose(p.rot[ij.x], p.rot[ij.y], p.pos[ij.y] + pv.shift[k] - p.pos[ij.x]);
  pv.pose[k] = P;
  pv.prune_q[k] = relative_quat(p.quat[ij.x], p.quat[ij.y]);
  pv.prune_t[k] = P.t;
}

// Per row of the full list: which partners lie within cutoff + inner skin (the narrow phase's test with the
// smaller reach), whether any does, and the kept partners' count (one atomic per warp).
__global__ void k_prune_mask(RigidRowsView rv, RigidPairsView pv, TemplateView t, double reach_extra,
                             unsigned long long* mask, int* flag, unsigned long long* counters) {
  const int r = blockIdx.x * blockDim.x + threadIdx.x;
  unsigned long long m = 0;
  if (r < rv.n) {
    const int4 h = rv.row[r];
    const RelPose P = pv.pose[h.x];
    const double4_32a A = t.off4[h.y];
    const Vec3 oa = xyz(A);
    const double ra = fabs(A.w);
    const double4_32a* oj = t.off4 + h.z;
    const size_t stride = static_cast<size_t>(rv.n);
    for (int e = 0; e < h.w; ++e) {
      const double4_32a B = oj[rv.nbr[e * stride + r]];
      Vec3 lever;
      const Vec3 d = pair_separation(P, oa, xyz(B), lever);
      const double lim = ra + fabs(B.w) + reach_extra;
      if (dot(d, d) < lim * lim) m |= 1ull << e;
    }
    mask[r] = m;
    flag[r] = m != 0;
  }
  const unsigned kept = warp_reduce_add(static_cast<unsigned>(__popcll(m)));
  if (lane_id() == 0 && kept) atomicAdd(&counters[0], static_cast<unsigned long long>(kept));
}

// The kept rows at their scanned positions, partners column-major at the inner list's stride (its capacity);
// the last row's thread writes the live count.
__global__ void k_prune_write(RigidRowsView rv, const unsigned long long* mask, const int* flag, const int* pos,
                              RigidRowsView inner, int* live, unsigned long long* counters) {
  const int r = blockIdx.x * blockDim.x + threadIdx.x;
  if (r >= rv.n) return;
  if (r == rv.n - 1) {
    *live = pos[r] + flag[r];
    counters[1] = static_cast<unsigned long long>(pos[r] + flag[r]);
  }
  if (!flag[r]) return;
  const int o = pos[r];
  int4 h = rv.row[r];
  const unsigned long long m = mask[r];
  const size_t stride = static_cast<size_t>(rv.n), istride = static_cast<size_t>(inner.n);
  int kept = 0;
  if (!inner.chunk) {  // column-major partners, as the full rows
    for (int e = 0; e < h.w; ++e)
      if (m >> e & 1ull) inner.nbr[kept++ * istride + o] = rv.nbr[e * stride + r];
    h.w = kept;
    inner.row[o] = h;
    return;
  }
  unsigned long long lo = 0, hi = 0;  // partners 0-3 and 4-7 of the chunk being filled
  auto flush = [&](int c) {
    inner.chunk[c * istride + o] = make_uint4(static_cast<unsigned>(lo), static_cast<unsigned>(lo >> 32),
                                              static_cast<unsigned>(hi), static_cast<unsigned>(hi >> 32));
    lo = hi = 0;
  };
  for (int e = 0; e < h.w; ++e) {
    if (!(m >> e & 1ull)) continue;
    const int k = kept % kChunkPartners;
    const unsigned long long b = rv.nbr[e * stride + r];
    if (k < 4) lo |= b << (16 * k);
    else hi |= b << (16 * (k - 4));
    if (++kept % kChunkPartners == 0) flush(kept / kChunkPartners - 1);
  }
  if (kept % kChunkPartners) flush(kept / kChunkPartners);
  h.w = kept;
  inner.row[o] = h;
}

// Row r of out is row order[r] of in, with its partners (column-major, out.n == in.n).
__global__ void k_gather_rows(RigidRowsView in, const int* order, RigidRowsView out) {
  const int r = blockIdx.x * blockDim.x + threadIdx.x;
  if (r >= in.n) return;
  const int src = order[r];
  const int4 h = in.row[src];
  out.row[r] = h;
  const size_t stride = static_cast<size_t>(in.n);
  for (int e = 0; e < h.w; ++e) out.nbr[e * stride + r] = in.nbr[e * stride + src];
}

__global__ void k_row_counts(RigidRowsView rv, int* counts) {
  const int r = blockIdx.x * blockDim.x + threadIdx.x;
  if (r < rv.n) counts[r] = rv.row[r].w;
}

__global__ void k_fill_entries(RigidRowsView rv, const int* offset) {
  const int r = blockIdx.x * blockDim.x + threadIdx.x;
  if (r >= rv.n) return;
  const int cnt = rv.row[r].w, o = offset[r];
  for (int e = 0; e < cnt; ++e) {
    rv.entry_row[o + e] = r;
    rv.entry_b[o + e] = rv.nbr[static_cast<size_t>(e) * rv.n + r];
  }
}

// One thread per template pair (entry): no thread waits for the longest row of its warp (rows have 1-10
// partners), at the price of loading a's record per entry instead of per row. Entries of a pair are contiguous,
// so the lanes of a warp that share a pair reduce before one atomic per value, as in the rows kernel.
template <bool Fixed, bool Energy, int Law>
__global__ void __launch_bounds__(256) k_rigid_entries(RigidRowsView rv, RigidPairsView pv, PlateletsView p,
                                                        TemplateView t, LawTable law, AccView acc) {
  const long long k = static_cast<long long>(blockIdx.x) * blockDim.x + threadIdx.x;
  using Acc = typename std::conditional<Fixed, long long, double>::type;
  Acc v[7] = {0, 0, 0, 0, 0, 0, 0};
  unsigned hits = 0, clamped = 0;
  double energy = 0;
  int key = -1;
  if (k < rv.n_entries) {
    const int4 h = rv.row[rv.entry_row[k]];
    key = h.x;
    const double4_32a A = t.off4[h.y];
    const Vec3 oa = xyz(A);
    Vec3 G{0, 0, 0};
    double fs = 0;
    add_partner<Energy, Law>(pv.pose[h.x], oa, fabs(A.w), A.w < 0 ? kEdge : kFace, t.off4[h.z + rv.entry_b[k]], law,
                             G, fs, hits, clamped, energy);
    if (hits) row_values<Fixed>(G, fs, oa, v);
  }
  commit_warp_sums<Fixed, Energy>(key, v, pv.acc, kPairStride, hits, clamped, energy, acc);
}

template <bool Fixed, bool Clear>
__global__ void k_rigid_scatter(RigidPairsView pv, PlateletsView p, AccView acc, RigidStatus* st) {
  wait_for_prior_kernel();  // the rows' pair sums
  allow_next_kernel();
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  if (k >= pv.lists->n_pairs) return;  // (the grid covers the pair slots)
  double s[7];
  load_pair_sums<Fixed>(pv.acc, k, s);
  if (Clear) {  // the next step's (poses in the rows kernel: no pose kernel clears them)
    unsigned long long* a = static_cast<unsigned long long*>(pv.acc) + static_cast<size_t>(k) * kPairStride;
#pragma unroll
    for (int c = 0; c < kPairStride; ++c) a[c] = 0;
  }
  if (s[6] == 0.0) return;  // no sphere pair of this platelet pair within the cutoff
  const int2 ij = pv.ij[k];
  const Mat3 Ri = p.rot[ij.x];
  double vi[7], vj[7];
  platelet_pair_values(s, Ri, true, pv.pose + k, vi);
  platelet_pair_values(s, Ri, false, pv.pose + k, vj);
  if (Fixed) {
    unsigned long long* ai = static_cast<unsigned long long*>(acc.plate) + static_cast<size_t>(ij.x) * kAccStride;
    unsigned long long* aj = static_cast<unsigned long long*>(acc.plate) + static_cast<size_t>(ij.y) * kAccStride;
    bool range = s[6] < 0;
    for (int c = 0; c < 7; ++c) {
      range |= !(fabs(vi[c]) < kFixedLimit) || !(fabs(vj[c]) < kFixedLimit);
      atomicAdd(ai + c, static_cast<unsigned long long>(to_fixed(vi[c])));
      atomicAdd(aj + c, static_cast<unsigned long long>(to_fixed(vj[c])));
    }
    if (range) st->out_of_range = 1;
  } else {
    double* ai = static_cast<double*>(acc.plate) + static_cast<size_t>(ij.x) * kAccStride;
    double* aj = static_cast<double*>(acc.plate) + static_cast<size_t>(ij.y) * kAccStride;
    for (int c = 0; c < 7; ++c) {
      atomicAdd(ai + c, vi[c]);
      atomicAdd(aj + c, vj[c]);
    }
  }
}

// One block per wall item of the servo's wall: the sum wall_tangent_stiffness (host/stages/servo.cpp) forms over the
// item's platelet, with the same screen (a plane's separation is affine in the template offset) and the same
// per-sphere term past it (sphere_wall_stiffness, include/claydem/system.hpp); thread 0 adds the warps' sums in warp order, so the value does not depend on scheduling. The
// rotation is formed from the quaternion, as the host forms it from a download.
__global__ void __launch_bounds__(kWallThreads) k_wall_stiffness(const int2* items, int first, PlateletsView p,
                                                                 TemplateView t, const WallsView* walls_dev,
                                                                 LawTable law, double* per_item) {
  __shared__ double part[kWallWarps];
  const int w = items[first + blockIdx.x].x, pl = items[first + blockIdx.x].y;
  const WallsView& walls = *walls_dev;
  const bool plane = walls.type[w] == 0;
  const Mat3 R = rotation_matrix(p.quat[pl]);
  const Vec3 x0 = p.pos[pl];
  const Vec3 nb = transpose_mul(R, walls.normal[w]);
  const double base = dot(x0 - walls.point[w], walls.normal[w]);
  const double cut = law.shape.cutoff;
  const double4_32a* o4 = t.off4 + p.offset_base[pl];
  double k = 0;
  for (int s = threadIdx.x; s < t.n; s += kWallThreads) {
    const double4_32a A = o4[s];
    const Vec3 off{A.x, A.y, A.z};
    const double rs = fabs(A.w);
    if (plane && base + dot(nb, off) - rs >= cut + 1e-9) continue;
    double ks;
    if (sphere_wall_stiffness(law.wall_coeffs(A.w < 0 ? kEdge : kFace), law.shape, plane ? 0 : 1, walls.point[w],
                              walls.normal[w], walls.radius[w], x0 + R * off, rs, ks))
      k += ks;
  }
  k = warp_sum_down(k);
  if (lane_id() == 0) part[threadIdx.x / kWarpSize] = k;
  __syncthreads();
  if (threadIdx.x != 0) return;
  double sum = part[0];
  for (int q = 1; q < kWallWarps; ++q) sum += part[q];
  per_item[blockIdx.x] = sum;
}

__global__ void k_pack_mirror(PlateletsView p, const double* wall_now, const double* wall_sum,
                              const unsigned long long* counters, const RigidStatus* st, HostMirrorRow* rows,
                              HostMirrorTail* tail, const double* stiffness, int n_stiffness) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < p.n) {
    rows[i] = HostMirrorRow{p.pos[i], p.quat[i], p.vel[i], p.angmom[i], p.force[i], p.torque[i], p.contact[i]};
    return;
  }
  const int k = i - p.n;  // the threads after the platelets' copy the tail, a value each
  if (k < kMaxWalls * kWallStride) {
    tail->wall_now[k] = wall_now[k];
    tail->wall_sum[k] = wall_sum[k];
  }
  if (k < 3) tail->counters[k] = counters[k];
  if (k == 0) {
    tail->status = *st;
    double kw = 0;
    for (int q = 0; q < n_stiffness; ++q) kw += stiffness[q];  // item order: the platelets' order, as on the host
    tail->wall_stiffness = kw;
  }
}

__global__ void k_batch_begin(PlateletsView p, Snapshot snap, const WallsView* walls, const double* wall_sum,
                              RigidStatus* st) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i == 0) {
    *snap.walls = *walls;
    for (int k = 0; k < kMaxWalls * kWallStride; ++k) snap.wall_sum[k] = wall_sum[k];
    st->violation = 0;
  }
  if (i >= p.n) return;
  snap.pos[i] = p.pos[i]; snap.quat[i] = p.quat[i]; snap.vel[i] = p.vel[i]; snap.angmom[i] = p.angmom[i];
  snap.force[i] = p.force[i]; snap.torque[i] = p.torque[i]; snap.contact[i] = p.contact[i];
}

__global__ void k_batch_restore(PlateletsView p, Snapshot snap, WallsView* walls, double* wall_sum) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i == 0) {
    *walls = *snap.walls;
    for (int k = 0; k < kMaxWalls * kWallStride; ++k) wall_sum[k] = snap.wall_sum[k];
  }
  if (i >= p.n) return;
  p.pos[i] = snap.pos[i]; p.quat[i] = snap.quat[i]; p.vel[i] = snap.vel[i]; p.angmom[i] = snap.angmom[i];
  p.force[i] = snap.force[i]; p.torque[i] = snap.torque[i]; p.contact[i] = snap.contact[i];
  p.rot[i] = rotation_matrix(snap.quat[i]);
}

// Calls f with the law form as a compile-time constant (std::integral_constant<int, form>).
template <class F>
void with_law_form(LawForm form, F&& f) {
  switch (form) {
    case LawForm::Fixed65Logistic:
      f(std::integral_constant<int, static_cast<int>(LawForm::Fixed65Logistic)>{});
      break;
    case LawForm::Fixed65:
      f(std::integral_constant<int, static_cast<int>(LawForm::Fixed65)>{});
      break;
    default:
      f(std::integral_constant<int, static_cast<int>(LawForm::General)>{});
  }
}

// The rows' blocks, then one block per wall item (RowWalls: none unless the fused step puts the walls here).
template <bool Fixed, bool Energy, int Loop>
void rows_dispatch_law(LawForm form, const RigidRowsView& rv, const RigidPairsView& pv, const PlateletsView& p,
                       const TemplateView& t, const LawTable& law, const AccView& acc, const RowWalls& w,
                       const RowPoses& ps, bool overlap, cudaStream_t s) {
  const int rows_blocks = blocks(rv.n, 256);
  with_law_form(form, [&](auto L) {
    constexpr int kLaw = decltype(L)::value;
    if (!Energy && ps.blocks > 0)  // poses, rows, walls (the fused step with backend.cuda.poses = "rows")
      launch_maybe_overlapped(overlap, k_rigid_rows<Fixed, false, kLaw, Loop, true, true>,
                              ps.blocks + rows_blocks + w.n_items, 256, s, rv, pv, p, t, law, acc, rows_blocks,
                              w.items, w.walls, ps);
    else if (!Energy && w.n_items > 0)  // (the energy evaluations keep their wall kernel: launch_rigid_rows)
      launch_maybe_overlapped(overlap, k_rigid_rows<Fixed, false, kLaw, Loop, true, false>, rows_blocks + w.n_items,
                              256, s, rv, pv, p, t, law, acc, rows_blocks, w.items, w.walls, RowPoses{});
    else
      launch_maybe_overlapped(overlap, k_rigid_rows<Fixed, Energy, kLaw, Loop, false, false>, rows_blocks, 256, s, rv,
                              pv, p, t, law, acc, rows_blocks, w.items, w.walls, RowPoses{});
  });
}

template <int Loop>
void rows_dispatch_modes(bool fixed, bool energy, LawForm form, const RigidRowsView& rv, const RigidPairsView& pv,
                         const PlateletsView& p, const TemplateView& t, const LawTable& law, const AccView& acc,
                         const RowWalls& w, const RowPoses& ps, bool overlap, cudaStream_t s) {
  constexpr bool kEnergy = Loop != kLoopPrefetch;  // the energy kernels of the other loops only
  if (fixed) {
    if (kEnergy && energy) rows_dispatch_law<true, kEnergy, Loop>(form, rv, pv, p, t, law, acc, w, ps, overlap, s);
    else rows_dispatch_law<true, false, Loop>(form, rv, pv, p, t, law, acc, w, ps, overlap, s);
  } else {
    if (kEnergy && energy) rows_dispatch_law<false, kEnergy, Loop>(form, rv, pv, p, t, law, acc, w, ps, overlap, s);
    else rows_dispatch_law<false, false, Loop>(form, rv, pv, p, t, law, acc, w, ps, overlap, s);
  }
}

template <bool Fixed, bool Energy>
void entries_dispatch_law(LawForm form, const RigidRowsView& rv, const RigidPairsView& pv, const PlateletsView& p,
                          const TemplateView& t, const LawTable& law, const AccView& acc, cudaStream_t s) {
  const int nb = blocks(rv.n_entries, 256);
  with_law_form(form, [&](auto L) {
    k_rigid_entries<Fixed, Energy, decltype(L)::value><<<nb, 256, 0, s>>>(rv, pv, p, t, law, acc);
  });
}

}  // namespace

void launch_broad_pairs(const PlateletsView& p, const int* ids, int id_span, const BoxView& box, double reach, int cap,
                        int2* ij, Vec3* shift, unsigned long long* keys, int* vals, unsigned* count, cudaStream_t s) {
  if (p.n == 0) return;
  k_broad_pairs<<<p.n, 128, 0, s>>>(p, ids, static_cast<unsigned long long>(id_span), box, reach, cap, ij, shift, keys,
                                    vals, count);
  CLAYDEM_CUDA_LAUNCH("k_broad_pairs");
}

void launch_gather_pairs(const int* order, int n, const int2* ij_in, const Vec3* shift_in, int2* ij, Vec3* shift,
                         cudaStream_t s) {
  if (n == 0) return;
  k_gather_pairs<<<blocks(n, 256), 256, 0, s>>>(order, n, ij_in, shift_in, ij, shift);
  CLAYDEM_CUDA_LAUNCH("k_gather_pairs");
}

int narrow_chunks(const TemplateView& t) { return (t.n + kWarpSize - 1) / kWarpSize; }

void launch_narrow(bool fill, const RigidPairsView& pv, const PlateletsView& p, const TemplateView& t,
                   const TemplateGridView& g, double reach_extra, int* pair_rows, int* chunk_rows,
                   const int* chunk_offset, const RigidRowsView& out, unsigned long long* counters, cudaStream_t s,
                   const NarrowStash& stash) {
  if (pv.n == 0) return;
  const int nc = narrow_chunks(t);
  const int nb = blocks(static_cast<long long>(pv.n) * nc * kWarpSize, 128);
  if (fill)
    k_narrow<true><<<nb, 128, 0, s>>>(pv, p, t, g, reach_extra, nc, pair_rows, chunk_rows, chunk_offset, out, counters,
                                      NarrowStash{});
  else
    k_narrow<false><<<nb, 128, 0, s>>>(pv, p, t, g, reach_extra, nc, pair_rows, chunk_rows, chunk_offset, out, counters,
                                       stash);
  CLAYDEM_CUDA_LAUNCH("k_narrow");
}

void launch_narrow_place(const NarrowStash& stash, int n_stashed, const int* chunk_offset, const RigidRowsView& out,
                         cudaStream_t s) {
  if (n_stashed == 0) return;
  k_narrow_place<<<blocks(n_stashed, 256), 256, 0, s>>>(stash, n_stashed, chunk_offset, out);
  CLAYDEM_CUDA_LAUNCH("k_narrow_place");
}

void launch_rigid_kick_drift(const PlateletsView& p, const TemplateView& t, const Dynamics& dyn, const StepLists* lists,
                             WallsView* walls, const AccView& acc, RigidStatus* st, cudaStream_t s) {
  k_rigid_kick_drift<<<blocks(p.n + 1, 128), 128, 0, s>>>(p, t, dyn, lists, walls, acc, st);
  CLAYDEM_CUDA_LAUNCH("k_rigid_kick_drift");
}

void launch_rigid_finish_kick_drift(const PlateletsView& p, const TemplateView& t, const AccView& acc, int n_walls,
                                    bool fixed, const Dynamics& dyn, const StepLists* lists, double* wall_now,
                                    double* wall_sum, WallsView* walls, RigidStatus* st, cudaStream_t s, bool overlap) {
  const int nb = blocks(p.n + std::max(1, n_walls * kWallStride), 128);
  launch_maybe_overlapped(overlap, fixed ? k_rigid_finish_kick_drift<true> : k_rigid_finish_kick_drift<false>, nb, 128,
                          s, p, t, acc, n_walls, dyn, lists, wall_now, wall_sum, walls, st);
  CLAYDEM_CUDA_LAUNCH("k_rigid_finish_kick_drift");
}

void launch_rigid_gather_finish(const PlatePairsView& g, const RigidPairsView& pv, const PlateletsView& p,
                                const TemplateView& t, const AccView& acc, int n_walls, bool fixed, bool kick_drift,
                                const Dynamics& dyn, double* wall_now, double* wall_sum,
                                WallsView* walls, RigidStatus* st, cudaStream_t s, bool overlap) {
  static_assert(kGatherThreads >= kMaxWalls * kWallStride, "the wall values' block has a thread for each");
  auto* kernel = fixed ? (kick_drift ? k_rigid_gather_finish<true, true> : k_rigid_gather_finish<true, false>)
                       : (kick_drift ? k_rigid_gather_finish<false, true> : k_rigid_gather_finish<false, false>);
  launch_maybe_overlapped(overlap, kernel, blocks(p.n, kGatherPlatelets) + 1, kGatherThreads, s, g, pv, p, t, acc,
                          n_walls, dyn, wall_now, wall_sum, walls, st);
  CLAYDEM_CUDA_LAUNCH("k_rigid_gather_finish");
}

void launch_rigid_pose_walls(const RigidPairsView& pv, const PlateletsView& p, double radius,
                             RigidStatus* st, const int2* items, int n_items, const TemplateView& t,
                             const WallsView* walls, const LawTable& law, const AccView& acc, bool fixed,
                             cudaStream_t s, bool overlap, Mat3* rot_copy) {
  const int pose_blocks = blocks(pv.n, kWallThreads), nb = pose_blocks + n_items;
  if (nb == 0) return;
  launch_maybe_overlapped(overlap, fixed ? k_rigid_pose_walls<true> : k_rigid_pose_walls<false>, nb, kWallThreads, s, pv,
                          p, radius, st, pose_blocks, items, t, walls, law, acc, rot_copy);
  CLAYDEM_CUDA_LAUNCH("k_rigid_pose_walls");
}

void launch_rigid_pose(const RigidPairsView& pv, const PlateletsView& p, double radius, RigidStatus* st,
                       cudaStream_t s) {
  if (pv.n == 0) return;
  k_rigid_pose<<<blocks(pv.n, 128), 128, 0, s>>>(pv, p, radius, st);
  CLAYDEM_CUDA_LAUNCH("k_rigid_pose");
}

void launch_rigid_rows(const RigidRowsView& rv, const RigidPairsView& pv, const PlateletsView& p,
                       const TemplateView& t, const LawTable& law, const AccView& acc, bool fixed, bool energy,
                       LawForm form, bool prefetch, cudaStream_t s, bool overlap, const RowWalls& walls,
                       const RowPoses& poses) {
  if (rv.n == 0 && walls.n_items == 0 && poses.blocks == 0) return;
  if (energy && (walls.n_items > 0 || poses.blocks > 0))
    throw std::logic_error("launch_rigid_rows: the energy evaluation's rows kernel has no wall or pose blocks");
  // The pruned list in chunks has one loop; prefetch applies to column-major partners. Energy evaluations are rare
  // (outputs, tests): the prefetching loop is not compiled for them.
  if (rv.chunk) rows_dispatch_modes<kLoopChunks>(fixed, energy, form, rv, pv, p, t, law, acc, walls, poses, overlap, s);
  else if (prefetch && !energy)
    rows_dispatch_modes<kLoopPrefetch>(fixed, false, form, rv, pv, p, t, law, acc, walls, poses, overlap, s);
  else rows_dispatch_modes<kLoopPlain>(fixed, energy, form, rv, pv, p, t, law, acc, walls, poses, overlap, s);
  CLAYDEM_CUDA_LAUNCH("k_rigid_rows");
}

int row_pose_blocks(int n_pairs) { return blocks(n_pairs, kWallThreads); }

void launch_row_order_keys(const RigidRowsView& rv, unsigned long long* keys, int* order, cudaStream_t s,
                           const unsigned long long* mask) {
  if (rv.n == 0) return;
  k_row_order_keys<<<blocks(rv.n, 256), 256, 0, s>>>(rv, keys, order, mask);
  CLAYDEM_CUDA_LAUNCH("k_row_order_keys");
}

void launch_prune_pose(const RigidPairsView& pv, const PlateletsView& p, cudaStream_t s) {
  if (pv.n == 0) return;
  k_prune_pose<<<blocks(pv.n, 128), 128, 0, s>>>(pv, p);
  CLAYDEM_CUDA_LAUNCH("k_prune_pose");
}

void launch_prune_mask(const RigidRowsView& rows, const RigidPairsView& pv, const TemplateView& t,
                       double reach_extra, unsigned long long* mask, int* flag, unsigned long long* counters,
                       cudaStream_t s) {
  if (rows.n == 0) return;
  k_prune_mask<<<blocks(rows.n, 256), 256, 0, s>>>(rows, pv, t, reach_extra, mask, flag, counters);
  CLAYDEM_CUDA_LAUNCH("k_prune_mask");
}

void launch_prune_write(const RigidRowsView& rows, const unsigned long long* mask, const int* flag, const int* pos,
                        const RigidRowsView& inner, int* live, unsigned long long* counters, cudaStream_t s) {
  if (rows.n == 0) return;
  k_prune_write<<<blocks(rows.n, 256), 256, 0, s>>>(rows, mask, flag, pos, inner, live, counters);
  CLAYDEM_CUDA_LAUNCH("k_prune_write");
}

void launch_gather_rows(const RigidRowsView& in, const int* order, const RigidRowsView& out, cudaStream_t s) {
  if (in.n == 0) return;
  k_gather_rows<<<blocks(in.n, 256), 256, 0, s>>>(in, order, out);
  CLAYDEM_CUDA_LAUNCH("k_gather_rows");
}

int row_order_key_bits(int n_pairs) {
  int bits = 1;
  while (bits < 57 && (1LL << bits) < n_pairs) ++bits;
  return bits + kRowCountBits;
}

void launch_row_counts(const RigidRowsView& rv, int* counts, cudaStream_t s) {
  if (rv.n == 0) return;
  k_row_counts<<<blocks(rv.n, 256), 256, 0, s>>>(rv, counts);
  CLAYDEM_CUDA_LAUNCH("k_row_counts");
}

void launch_fill_entries(const RigidRowsView& rv, const int* entry_offset, cudaStream_t s) {
  if (rv.n == 0) return;
  k_fill_entries<<<blocks(rv.n, 256), 256, 0, s>>>(rv, entry_offset);
  CLAYDEM_CUDA_LAUNCH("k_fill_entries");
}

void launch_rigid_entries(const RigidRowsView& rv, const RigidPairsView& pv, const PlateletsView& p,
                          const TemplateView& t, const LawTable& law, const AccView& acc, bool fixed, bool energy,
                          LawForm form, cudaStream_t s) {
  if (rv.n_entries == 0) return;
  if (fixed) {
    if (energy) entries_dispatch_law<true, true>(form, rv, pv, p, t, law, acc, s);
    else entries_dispatch_law<true, false>(form, rv, pv, p, t, law, acc, s);
  } else {
    if (energy) entries_dispatch_law<false, true>(form, rv, pv, p, t, law, acc, s);
    else entries_dispatch_law<false, false>(form, rv, pv, p, t, law, acc, s);
  }
  CLAYDEM_CUDA_LAUNCH("k_rigid_entries");
}

void launch_rigid_scatter(const RigidPairsView& pv, const PlateletsView& p, const AccView& acc, bool fixed,
                          RigidStatus* st, cudaStream_t s, bool overlap, bool clear) {
  if (pv.n == 0) return;
  auto* kernel = fixed ? (clear ? k_rigid_scatter<true, true> : k_rigid_scatter<true, false>)
                       : (clear ? k_rigid_scatter<false, true> : k_rigid_scatter<false, false>);
  launch_maybe_overlapped(overlap, kernel, blocks(pv.n, 128), 128, s, pv, p, acc, st);
  CLAYDEM_CUDA_LAUNCH("k_rigid_scatter");
}

void launch_pack_mirror(const PlateletsView& p, const double* wall_now, const double* wall_sum,
                        const unsigned long long* counters, const RigidStatus* st, HostMirrorRow* rows,
                        HostMirrorTail* tail, const double* stiffness, int n_stiffness, cudaStream_t s) {
  k_pack_mirror<<<blocks(p.n + kMaxWalls * kWallStride, 128), 128, 0, s>>>(p, wall_now, wall_sum, counters, st, rows,
                                                                            tail, stiffness, n_stiffness);
  CLAYDEM_CUDA_LAUNCH("k_pack_mirror");
}

void launch_wall_stiffness(const int2* items, int first, int n, const PlateletsView& p, const TemplateView& t,
                           const WallsView* walls, const LawTable& law, double* per_item, cudaStream_t s) {
  if (n <= 0) return;
  k_wall_stiffness<<<n, kWallThreads, 0, s>>>(items, first, p, t, walls, law, per_item);
  CLAYDEM_CUDA_LAUNCH("k_wall_stiffness");
}

void launch_batch_begin(const PlateletsView& p, const Snapshot& snap, const WallsView* walls, const double* wall_sum,
                        RigidStatus* st, cudaStream_t s) {
  k_batch_begin<<<blocks(p.n > 0 ? p.n : 1, 128), 128, 0, s>>>(p, snap, walls, wall_sum, st);
  CLAYDEM_CUDA_LAUNCH("k_batch_begin");
}

void launch_batch_restore(const PlateletsView& p, const Snapshot& snap, WallsView* walls, double* wall_sum,
                          cudaStream_t s) {
  k_batch_restore<<<blocks(p.n > 0 ? p.n : 1, 128), 128, 0, s>>>(p, snap, walls, wall_sum);
  CLAYDEM_CUDA_LAUNCH("k_batch_restore");
}

}  // namespace claydem::cuda
