// Rigid-body integration on the device, one thread per platelet, with the shared kick/drift of
// claydem/rigid_body.hpp (the CPU backend runs the same functions). No reductions except the rebuild and
// prune flag bits, set with atomicOr by the platelets that need them.
#include <algorithm>

#include "cuda_check.hpp"
#include "kernels.hpp"
#include "rigid_kernels.hpp"
#include "step_parts.cuh"

namespace claydem::cuda {

namespace {

__global__ void k_rotations(PlateletsView p) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i < p.n) p.rot[i] = rotation_matrix(p.quat[i]);
}

__global__ void k_kick_drift(PlateletsView p, TemplateView t, Dynamics dyn, double half_skin, double half_inner,
                             int* flag) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= p.n) return;
  Vec3 vel, L, x;
  Quat q;
  kick_drift_store(i, p, t, dyn, vel, L, x, q);
  // Rare (a few platelets on the steps that need it), so plain atomics.
  if (displacement_bound(p.ref_pos[i], p.ref_quat[i], x, q, t.bounding_radius) > half_skin) atomicOr(flag, 1);
  if (displacement_bound(p.prune_pos[i], p.prune_quat[i], x, q, t.bounding_radius) > half_inner) atomicOr(flag, 2);
}

template <bool Fixed>
__global__ void k_finish(PlateletsView p, TemplateView t, AccView acc, int n_walls, bool do_kick, Dynamics dyn,
                         bool accumulate, double* wall_now, double* wall_sum, int* flag, bool clear, RigidStatus* st) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  // The threads past the platelets take the wall values, one each: thread 0 walking them in series waited on two
  // dependent global accesses per value (ncu on an H100: 7.5 us for the kernel before, 5.3 after, session 13).
  if (i >= p.n) {
    const int k = i - p.n;
    if (k < n_walls * kWallStride) finish_wall_value<Fixed>(k, acc, wall_now, wall_sum, accumulate, clear);
    if (k == 0) {
      if (flag) *flag = 0;
      if (Fixed && st && acc.counters[3]) st->out_of_range = 1;
    }
    return;
  }
  finish_platelet<Fixed>(i, p, t, acc, do_kick, dyn, clear, st);
}

__global__ void k_scale_velocities(PlateletsView p, double factor) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= p.n) return;
  p.vel[i] = factor * p.vel[i];
  p.angmom[i] = factor * p.angmom[i];
}

inline int blocks(long long n, int t) { return static_cast<int>((n + t - 1) / t); }

}  // namespace

void launch_rotations(const PlateletsView& p, cudaStream_t s) {
  if (p.n == 0) return;
  k_rotations<<<blocks(p.n, 128), 128, 0, s>>>(p);
  CLAYDEM_CUDA_LAUNCH("k_rotations");
}

void launch_scale_velocities(const PlateletsView& p, double factor, cudaStream_t s) {
  if (p.n == 0) return;
  k_scale_velocities<<<blocks(p.n, 128), 128, 0, s>>>(p, factor);
  CLAYDEM_CUDA_LAUNCH("k_scale_velocities");
}

void launch_kick_drift(const PlateletsView& p, const TemplateView& t, const Dynamics& dyn, double half_skin,
                       double half_inner_skin, int* flag, cudaStream_t s) {
  if (p.n == 0) return;
  k_kick_drift<<<blocks(p.n, 128), 128, 0, s>>>(p, t, dyn, half_skin, half_inner_skin, flag);
  CLAYDEM_CUDA_LAUNCH("k_kick_drift");
}

void launch_finish(const PlateletsView& p, const TemplateView& t, const AccView& acc, int n_walls, bool fixed,
                   bool kick, const Dynamics& dyn, bool accumulate, double* wall_now, double* wall_sum, int* flag,
                   cudaStream_t s, bool clear_acc, RigidStatus* status) {
  const int nb = blocks(p.n + std::max(1, n_walls * kWallStride), 128);  // the wall values' threads after the platelets'
  if (fixed)
    k_finish<true><<<nb, 128, 0, s>>>(p, t, acc, n_walls, kick, dyn, accumulate, wall_now, wall_sum, flag, clear_acc,
                                      status);
  else
    k_finish<false><<<nb, 128, 0, s>>>(p, t, acc, n_walls, kick, dyn, accumulate, wall_now, wall_sum, flag, clear_acc,
                                       status);
  CLAYDEM_CUDA_LAUNCH("k_finish");
}

}  // namespace claydem::cuda
