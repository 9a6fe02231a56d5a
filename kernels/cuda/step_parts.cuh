// The per-thread parts of the rigid path's step kernels, written once so that the split step (one kernel per
// part) and the fused step (backend.cuda.step = "fused": two parts per kernel) run the same instructions on the
// same values: a fused trajectory is the split one bit for bit in fixed mode (GPUBackend.FusedStepIsTheSplitStep).
// Included only by .cu files.
#pragma once
#include <type_traits>

#include "claydem/rigid_pairs.hpp"
#include "kernels.hpp"
#include "rigid_kernels.hpp"
#include "warp_reduce.cuh"

namespace claydem::cuda {

// --- finish: accumulators -> forces, torques, wall values; the second half kick ---------------------------------

// The sums the finish kernel's block gathers for a platelet from its pairs (backend.cuda.scatter = "finish"): integers in fixed mode,
// which add to the accumulator's integer as the scatter's atomics would (modulo 2^64), else doubles.
template <bool Fixed>
using GatheredWord = typename std::conditional<Fixed, unsigned long long, double>::type;

// Platelet i's accumulated sums (plus `gathered`, the pair sums its block gathered, when not null) as its force,
// torque and contact sum (cleared when clear), then (do_kick) the kick of dt/2.
template <bool Fixed>
__device__ __forceinline__ void finish_platelet(int i, const PlateletsView& p, const TemplateView& t, const AccView& acc,
                                                bool do_kick, const Dynamics& dyn, bool clear, RigidStatus* st,
                                                const GatheredWord<Fixed>* gathered = nullptr) {
  double a[7];
  long long* word = static_cast<long long*>(acc.plate) + static_cast<size_t>(i) * kAccStride;
  for (int k = 0; k < 7; ++k) {
    if (Fixed) {
      unsigned long long w = static_cast<unsigned long long>(word[k]);
      if (gathered) w += static_cast<unsigned long long>(gathered[k]);
      a[k] = static_cast<long long>(w) * kFixedInv;
    } else {
      double w = reinterpret_cast<double*>(word)[k];
      if (gathered) w += static_cast<double>(gathered[k]);
      a[k] = w;
    }
    if (clear) word[k] = 0;  // the next step's accumulators (0 is 0.0 too), so the step needs no memset
  }
  const Vec3 f{a[0], a[1], a[2]}, tq{a[3], a[4], a[5]};
  if (st && !isfinite(a[0] + a[1] + a[2] + a[3] + a[4] + a[5])) st->nonfinite = 1;
  if (Fixed && st && !(a[6] >= 0 && a[6] < kFixedSumLimit)) st->out_of_range = 1;
  p.force[i] = f;
  p.torque[i] = tq;
  p.contact[i] = a[6];
  if (do_kick) {
    Vec3 vel = p.vel[i], L = p.angmom[i];
    kick(vel, L, p.quat[i], f, tq, t.mass, t.inertia, dyn.gravity, dyn.damping, 0.5 * dyn.dt);
    p.vel[i] = vel;
    p.angmom[i] = L;
  }
}

// Wall value k (wall k / kWallStride): the step's value, added to the batch's sum when accumulate.
template <bool Fixed>
__device__ __forceinline__ void finish_wall_value(int k, const AccView& acc, double* wall_now, double* wall_sum,
                                                  bool accumulate, bool clear) {
  const double v = Fixed ? static_cast<long long*>(acc.wall)[k] * kFixedInv : static_cast<double*>(acc.wall)[k];
  wall_now[k] = v;
  if (accumulate) wall_sum[k] += v;
  if (clear) static_cast<long long*>(acc.wall)[k] = 0;
}

// --- kick + drift: the first half kick, the drift, the platens' motion ---------------------------------------------

// Platelet i's first half kick and drift, stored with its rotation matrix: written once for both integrators (the
// sphere path's k_kick_drift and the rigid path's kick + drift). Leaves the new state in vel, L, x, q.
__device__ __forceinline__ void kick_drift_store(int i, const PlateletsView& p, const TemplateView& t,
                                                 const Dynamics& dyn, Vec3& vel, Vec3& L, Vec3& x, Quat& q) {
  vel = p.vel[i]; L = p.angmom[i]; x = p.pos[i];
  q = p.quat[i];
  kick(vel, L, q, p.force[i], p.torque[i], t.mass, t.inertia, dyn.gravity, dyn.damping, 0.5 * dyn.dt);
  drift(x, q, L, vel, t.inertia, dyn.dt);
  p.vel[i] = vel; p.angmom[i] = L; p.pos[i] = x; p.quat[i] = q;
  p.rot[i] = rotation_matrix(q);
}

// Returns how far platelet i's centre is from its pose at the rebuild (0 for a non-finite state, which is flagged).
__device__ __forceinline__ double rigid_kick_drift_platelet(int i, const PlateletsView& p, const TemplateView& t,
                                                            const Dynamics& dyn, RigidStatus* st) {
  Vec3 vel, L, x;
  Quat q;
  kick_drift_store(i, p, t, dyn, vel, L, x, q);
  double moved = norm(x - p.ref_pos[i]);
  if (!(moved < 1e300) || !isfinite(vel.x + vel.y + vel.z + L.x + L.y + L.z + q.w)) {
    st->nonfinite = 1;
    moved = 0;
  }
  return moved;
}

// The platens move before the forces of the step, as in the sphere path (there on the host). Explicit roundings:
// no contraction into an FMA, so the motion is the host's expression. Also clears the step's pair counters.
__device__ __forceinline__ void move_platens(WallsView* walls, const Dynamics& dyn, const AccView& acc) {
  for (int w = 0; w < walls->n; ++w)
    if (walls->type[w] == 0 && walls->speed[w] != 0.0) {
      const double s = __dmul_rn(walls->speed[w], dyn.dt);
      Vec3& x = walls->point[w];
      const Vec3 n = walls->normal[w];
      x.x = __dadd_rn(x.x, __dmul_rn(s, n.x));
      x.y = __dadd_rn(x.y, __dmul_rn(s, n.y));
      x.z = __dadd_rn(x.z, __dmul_rn(s, n.z));
    }
  acc.counters[0] = 0;
  acc.counters[1] = 0;
  acc.counters[3] = 0;  // the out-of-range rows of this step (finish reads it)
}

__device__ __forceinline__ double warp_max_double(double v) {
#pragma unroll
  for (int o = kWarpSize / 2; o > 0; o >>= 1) v = fmax(v, warp_shfl_xor(v, o));
  return v;
}
// Non-negative doubles order like their bit patterns.
__device__ __forceinline__ void atomic_max_nonneg(unsigned long long* slot, double v) {
  atomicMax(slot, static_cast<unsigned long long>(__double_as_longlong(v)));
}

// The warp's largest centre displacement into the status (every lane calls).
__device__ __forceinline__ void record_centre_bound(double moved, double half_skin, RigidStatus* st) {
  moved = warp_max_double(moved);
  if (lane_id() == 0 && moved > 0) {
    atomic_max_nonneg(&st->max_centre_bound, moved);
    if (moved >= half_skin) atomicOr(&st->violation, 2);
  }
}

// --- relative poses ----------------------------------------------------------------------------------------------

// Platelet pair (ij, its periodic shift)'s relative pose from the drifted platelets: the one expression of it in a
// step, whether the pose kernel stores it or a row of the rows kernel forms it (backend.cuda.poses = "rows").
__device__ __forceinline__ RelPose pair_pose_now(int2 ij, const Vec3& shift, const PlateletsView& p) {
  return relative_pose(p.rot[ij.x], p.rot[ij.y], p.pos[ij.y] + shift - p.pos[ij.x]);
}

// Platelet pair k's relative pose, stored, and (Clear) its pair accumulator cleared; returns its motion bound since
// the rebuild and (pruned rows: pv.prune_q set) in `inner` its bound since the last prune, else 0. Without Clear (the
// pose blocks of the rows kernel, which run beside the rows adding into the accumulators) the scatter clears them.
template <bool Clear = true>
__device__ __forceinline__ double rigid_pose_pair(int k, const RigidPairsView& pv, const PlateletsView& p,
                                                  double radius, double& inner) {
  const int2 ij = pv.ij[k];
  const RelPose P = pair_pose_now(ij, pv.shift[k], p);
  pv.pose[k] = P;
  const Quat qrel = relative_quat(p.quat[ij.x], p.quat[ij.y]);
  // The relative bound, or (for far pairs, where i's rotation swings t) the two platelets' own bounds.
  const double rel = relative_motion_bound(pv.ref_q[k], pv.ref_t[k], qrel, P.t, radius);
  const double own = displacement_bound(p.ref_pos[ij.x], p.ref_quat[ij.x], p.pos[ij.x], p.quat[ij.x], radius) +
                     displacement_bound(p.ref_pos[ij.y], p.ref_quat[ij.y], p.pos[ij.y], p.quat[ij.y], radius);
  double bound = fmin(rel, own);
  if (!(bound < 1e300)) bound = 1e300;
  inner = 0;
  if (pv.prune_q) {  // the same two bounds from the poses at the last prune
    const double rel_in = relative_motion_bound(pv.prune_q[k], pv.prune_t[k], qrel, P.t, radius);
    const double own_in =
        displacement_bound(p.prune_pos[ij.x], p.prune_quat[ij.x], p.pos[ij.x], p.quat[ij.x], radius) +
        displacement_bound(p.prune_pos[ij.y], p.prune_quat[ij.y], p.pos[ij.y], p.quat[ij.y], radius);
    inner = fmin(rel_in, own_in);
    if (!(inner < 1e300)) inner = 1e300;
  }
  if (Clear) {
    unsigned long long* a = static_cast<unsigned long long*>(pv.acc) + static_cast<size_t>(k) * kPairStride;
#pragma unroll
    for (int c = 0; c < kPairStride; ++c) a[c] = 0;  // 0 is 0.0 in both modes
  }
  return bound;
}

// The warp's largest pair bounds into the status (every lane calls): since the rebuild against the skin, and
// since the last prune against the inner skin (inner_skin 0: rows not pruned).
__device__ __forceinline__ void record_pair_bound(double bound, double skin, RigidStatus* st, double inner,
                                                  double inner_skin) {
  bound = warp_max_double(bound);
  if (inner_skin > 0) inner = warp_max_double(inner);
  if (lane_id() == 0) {
    if (bound > 0) {
      atomic_max_nonneg(&st->max_pair_bound, bound);
      if (bound >= skin) atomicOr(&st->violation, 1);
    }
    if (inner_skin > 0 && inner > 0) {
      atomic_max_nonneg(&st->max_prune_bound, inner);
      if (inner >= inner_skin) atomicOr(&st->violation, 4);
    }
  }
}

// This thread's pair (one a thread of the grid or of its pose blocks): its pose and bounds into the status (every
// lane calls). The pose kernel, the fused pose + walls kernel and the rows kernel's pose blocks (Clear = false) run it.
// The live pair count and the skins are the device's (pv.lists), so that a rebuild changes no launch argument.
template <bool Clear = true>
__device__ __forceinline__ void pose_thread(const RigidPairsView& pv, const PlateletsView& p, double radius,
                                            RigidStatus* st) {
  const int k = blockIdx.x * blockDim.x + threadIdx.x;
  const StepLists& lists = *pv.lists;
  double inner = 0;
  const double bound = k < lists.n_pairs ? rigid_pose_pair<Clear>(k, pv, p, radius, inner) : 0.0;
  record_pair_bound(bound, lists.skin, st, inner, lists.inner_skin);
}

// --- walls -------------------------------------------------------------------------------------------------------

// One block per (wall, platelet) item: its threads stride over the template spheres (3-4 each for 781), so an
// item's serial walk is short; the ~400 items of a reduced cylinder are ~400 blocks instead of ~100 blocks of one
// warp per item, which filled 0.2 of a wave (ncu on an H100, reduced D: 25 us a step as warps, 13 us as blocks,
// session 12). Thread 0 adds the warps' partial sums in warp order, so an item's sums do not depend on scheduling.
constexpr int kWallThreads = 256;
constexpr int kWallWarps = kWallThreads / kWarpSize;
// 7 platelet values, the sum of normal law forces (the wall's fourth value), energy. The force on the wall is
// minus the platelet's: negation is exact, so -(sum) is bitwise the sum of the negated terms.
constexpr int kWallValues = 9;

// This thread's spheres of platelet pl against wall w (a plane when Plane, else the inside of a cylinder), added
// to v, hits and clamped. A screen in the platelet's frame rejects the spheres that are surely beyond the cutoff
// (most of them) before the world position is formed; it errs by rounding only (~1e-14 um at 40 um), far inside
// its 1e-9 um margin, and the spheres it passes are evaluated by the exact expressions of wall_separation.
// Reload: the pose and the wall are loaded again past the screen (few spheres pass it; L1 hits) instead of held in
// registers through the loop, for the rows kernel's 64 registers (walls = "rows"); the same values, the same sums.
template <bool Plane, bool Energy, bool Reload = false>
__device__ __forceinline__ void wall_item_spheres(const WallsView& walls, int w, const PlateletsView& p, int pl,
                                                  const TemplateView& t, const LawTable& law, double (&v)[9],
                                                  unsigned& hits, unsigned& clamped) {
  constexpr double kScreenMargin = 1e-9;
  const double reach = law.shape.cutoff + kScreenMargin;
  Vec3 a, b;  // plane: the normal in the body frame (a); cylinder: the world x and y rows of R (a, b)
  double ca, cb;  // plane: the centre's distance (ca); cylinder: the centre's x and y from the axis
  {
    const Mat3 R = p.rot[pl];
    const Vec3 x0 = p.pos[pl], wp = walls.point[w];
    if (Plane) {
      a = transpose_mul(R, walls.normal[w]);
      ca = dot(x0 - wp, walls.normal[w]);
      b = Vec3{0, 0, 0};
      cb = 0;
    } else {
      a = Vec3{R.m[0], R.m[1], R.m[2]};
      b = Vec3{R.m[3], R.m[4], R.m[5]};
      ca = x0.x - wp.x;
      cb = x0.y - wp.y;
    }
  }
  const double wr_held = Reload ? 0.0 : walls.radius[w];
  const Mat3 R_held = Reload ? Mat3{} : p.rot[pl];
  const Vec3 x0_held = Reload ? Vec3{} : p.pos[pl];
  const Vec3 wp_held = Reload ? Vec3{} : walls.point[w], wn_held = Reload ? Vec3{} : walls.normal[w];
  const double4_32a* o4 = t.off4 + p.offset_base[pl];  // offset and signed radius in one 32-byte record
  for (int s = threadIdx.x; s < t.n; s += kWallThreads) {
    const double4_32a A = o4[s];
    const Vec3 off{A.x, A.y, A.z};
    const double rs = fabs(A.w);
    if (Plane) {
      if (ca + dot(a, off) - rs >= reach) continue;
    } else {
      const double inner = (Reload ? walls.radius[w] : wr_held) - rs - reach;
      const double dx = ca + dot(a, off), dy = cb + dot(b, off);
      if (inner > 0 && dx * dx + dy * dy < inner * inner) continue;
    }
    const Mat3 R = Reload ? p.rot[pl] : R_held;
    const Vec3 o = R * off;
    Vec3 dir;
    const double r = wall_separation(Plane ? 0 : 1, Reload ? walls.point[w] : wp_held,
                                     Reload ? walls.normal[w] : wn_held, Reload ? walls.radius[w] : wr_held,
                                     (Reload ? p.pos[pl] : x0_held) + o, rs, dir);
    if (r >= law.shape.cutoff) continue;
    clamped += r < law.shape.r_min;
    const LawCoeffs& c = law.wall_coeffs(A.w < 0 ? kEdge : kFace);
    const double f = law_force(c, law.shape, r);
    if (Energy) v[8] += law_energy(c, law.shape, r);
    ++hits;
    const Vec3 g = f * dir;
    const Vec3 tq = cross(o, g);
    v[0] += g.x; v[1] += g.y; v[2] += g.z; v[3] += tq.x; v[4] += tq.y; v[5] += tq.z; v[6] += fabs(f);
    v[7] += f;
  }
}

// Every thread of the block calls it, with blockDim.x == kWallThreads.
template <bool Fixed, bool Energy, bool Reload = false>
__device__ __forceinline__ void wall_item_forces(int item, const int2* items, const PlateletsView& p,
                                                 const TemplateView& t, const WallsView* walls_dev,
                                                 const LawTable& law, const AccView& acc) {
  __shared__ double part[kWallWarps][kWallValues];
  __shared__ unsigned counts[kWallWarps][2];
  const int lane = lane_id(), warp = static_cast<int>(threadIdx.x) / kWarpSize;
  const int w = items[item].x, pl = items[item].y;
  const WallsView& walls = *walls_dev;
  double v[kWallValues] = {0, 0, 0, 0, 0, 0, 0, 0, 0};  // v[7]: sum of f, v[8]: energy
  unsigned hits = 0, clamped = 0;
  if (walls.type[w] == 0)
    wall_item_spheres<true, Energy, Reload>(walls, w, p, pl, t, law, v, hits, clamped);
  else
    wall_item_spheres<false, Energy, Reload>(walls, w, p, pl, t, law, v, hits, clamped);
  // A warp without a hit holds +0.0 in every value, so its sums are skipped: they would be +0.0, bit for bit.
  const bool any_hit = warp_any(hits != 0);
  if (any_hit) {
    const int n_values = Energy ? kWallValues : kWallValues - 1;
#pragma unroll
    for (int k = 0; k < kWallValues; ++k)
      if (k < n_values) v[k] = warp_sum_down(v[k]);
    hits = warp_reduce_add(hits);
    clamped = warp_reduce_add(clamped);
  }
  if (lane == 0) {
    for (int k = 0; k < kWallValues; ++k) part[warp][k] = v[k];
    counts[warp][0] = hits;
    counts[warp][1] = clamped;
  }
  __syncthreads();
  if (threadIdx.x != 0) return;
  hits = counts[0][0];
  clamped = counts[0][1];
  for (int q = 1; q < kWallWarps; ++q) {
    hits += counts[q][0];
    clamped += counts[q][1];
    for (int k = 0; k < kWallValues; ++k) part[0][k] += part[q][k];
  }
  if (hits == 0) return;
  const double* sum = part[0];
  if (clamped) atomicAdd(&acc.counters[2], static_cast<unsigned long long>(clamped));
  if (Fixed) {
    if (!(sum[6] < kFixedLimit)) atomicAdd(&acc.counters[3], 1ull);
    unsigned long long* a = static_cast<unsigned long long*>(acc.plate) + static_cast<size_t>(pl) * kAccStride;
    for (int k = 0; k < 7; ++k) atomicAdd(a + k, static_cast<unsigned long long>(to_fixed(sum[k])));
    unsigned long long* b = static_cast<unsigned long long*>(acc.wall) + w * kWallStride;
    for (int k = 0; k < 3; ++k) atomicAdd(b + k, static_cast<unsigned long long>(to_fixed(-sum[k])));
    atomicAdd(b + 3, static_cast<unsigned long long>(to_fixed(sum[7])));
  } else {
    double* a = static_cast<double*>(acc.plate) + static_cast<size_t>(pl) * kAccStride;
    for (int k = 0; k < 7; ++k) atomicAdd(a + k, sum[k]);
    double* b = static_cast<double*>(acc.wall) + w * kWallStride;
    for (int k = 0; k < 3; ++k) atomicAdd(b + k, -sum[k]);
    atomicAdd(b + 3, sum[7]);
  }
  atomicAdd(&acc.counters[1], static_cast<unsigned long long>(hits));
  if (Energy) atomicAdd(acc.energy, sum[8]);
}

}  // namespace claydem::cuda
