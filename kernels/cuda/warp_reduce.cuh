// Warp-level helpers shared by the pair kernels, written for the warp the target has: 32 lanes on NVIDIA (the
// *_sync intrinsics over the full mask), 64 on AMD CDNA (gfx9: a wavefront of 64, HIP's mask-free intrinsics and
// 64-bit lane masks; __match_any_sync and __reduce_*_sync have no HIP form and are emulated). A kernel that maps
// a warp to a work item strides by kWarpSize (gpu_runtime.hpp) and calls these with every lane of the warp.
// Included only by .cu files.
#pragma once
#include "gpu_runtime.hpp"
#include "kernels.hpp"

namespace claydem::cuda {

#if defined(__HIPCC__)
using LaneMask = unsigned long long;
#else
using LaneMask = unsigned;
constexpr unsigned kFull = 0xffffffffu;
#endif

__device__ __forceinline__ int lane_id() { return static_cast<int>(threadIdx.x) & (kWarpSize - 1); }

#if defined(__HIPCC__)
__device__ __forceinline__ LaneMask warp_ballot(bool p) { return __ballot(p); }
__device__ __forceinline__ bool warp_any(bool p) { return __any(p); }
template <class T>
__device__ __forceinline__ T warp_shfl(T v, int src) { return __shfl(v, src); }
template <class T>
__device__ __forceinline__ T warp_shfl_down(T v, int delta) { return __shfl_down(v, static_cast<unsigned>(delta)); }
template <class T>
__device__ __forceinline__ T warp_shfl_xor(T v, int mask) { return __shfl_xor(v, mask); }
__device__ __forceinline__ int lane_popc(LaneMask m) { return static_cast<int>(__popcll(m)); }
__device__ __forceinline__ int lane_ffs(LaneMask m) { return static_cast<int>(__ffsll(m)); }
// The lanes whose key equals this lane's (every lane calls): one round per distinct key in the warp.
__device__ __forceinline__ LaneMask warp_match_any(int key) {
  LaneMask left = warp_ballot(true), mine = 0;
  while (left) {
    const int k = warp_shfl(key, lane_ffs(left) - 1);
    const LaneMask group = warp_ballot(key == k);
    if (key == k) mine = group;
    left &= ~group;
  }
  return mine;
}
__device__ __forceinline__ unsigned warp_reduce_add(unsigned v) {
#pragma unroll
  for (int o = kWarpSize / 2; o > 0; o >>= 1) v += warp_shfl_xor(v, o);
  return v;
}
__device__ __forceinline__ unsigned warp_reduce_max(unsigned v) {
#pragma unroll
  for (int o = kWarpSize / 2; o > 0; o >>= 1) v = max(v, warp_shfl_xor(v, o));
  return v;
}
#else
__device__ __forceinline__ LaneMask warp_ballot(bool p) { return __ballot_sync(kFull, p); }
__device__ __forceinline__ bool warp_any(bool p) { return __any_sync(kFull, p); }
template <class T>
__device__ __forceinline__ T warp_shfl(T v, int src) { return __shfl_sync(kFull, v, src); }
template <class T>
__device__ __forceinline__ T warp_shfl_down(T v, int delta) { return __shfl_down_sync(kFull, v, delta); }
template <class T>
__device__ __forceinline__ T warp_shfl_xor(T v, int mask) { return __shfl_xor_sync(kFull, v, mask); }
__device__ __forceinline__ int lane_popc(LaneMask m) { return __popc(m); }
__device__ __forceinline__ int lane_ffs(LaneMask m) { return __ffs(m); }
__device__ __forceinline__ LaneMask warp_match_any(int key) { return __match_any_sync(kFull, key); }
__device__ __forceinline__ unsigned warp_reduce_add(unsigned v) { return __reduce_add_sync(kFull, v); }
__device__ __forceinline__ unsigned warp_reduce_max(unsigned v) { return __reduce_max_sync(kFull, v); }
#endif

// Sum over the lanes of a double (a tree of shuffles: the same order on every target of one warp size).
__device__ __forceinline__ double warp_sum_down(double v) {
#pragma unroll
  for (int o = kWarpSize / 2; o > 0; o >>= 1) v += warp_shfl_down(v, o);
  return v;
}

__device__ __forceinline__ long long to_fixed(double v) { return __double2ll_rn(v * kFixedScale); }

// Sum of v over the lanes whose key equals this lane's; the result is valid in the group's lowest lane,
// which is reported by leader. Every lane of the warp must call it.
template <class T, int N>
__device__ __forceinline__ void peer_reduce(int key, T (&v)[N], bool& leader) {
  const int lane = lane_id();
  LaneMask peers = warp_match_any(key);
  int rank = lane_popc(peers & ((LaneMask(1) << lane) - 1));
  leader = rank == 0;
  peers &= ~((LaneMask(2) << lane) - 1);  // strictly higher lanes of the group (the last lane: none)
  while (warp_any(peers != 0)) {
    const int next = lane_ffs(peers);  // 1-based lane of the next remaining higher peer, 0 if none
#pragma unroll
    for (int k = 0; k < N; ++k) {
      const T o = warp_shfl(v[k], (next - 1) & (kWarpSize - 1));
      if (next) v[k] += o;
    }
    // Lanes at odd rank have been absorbed by their lower neighbour: drop them from every group.
    peers &= warp_ballot(!(rank & 1));
    rank >>= 1;
  }
}

// The end of a pair kernel: the lanes that share a key reduce their seven sums into its lowest lane, which adds
// each non-zero one with one atomic to base[key * stride + k] (integer atomics in fixed mode); the warp's hit,
// clamp and energy counts go to the counters. Every lane of the warp must call it.
template <bool Fixed, bool Energy, class T>
__device__ __forceinline__ void commit_warp_sums(int key, T (&v)[7], void* base, int stride, unsigned hits,
                                                 unsigned clamped, double energy, const AccView& acc) {
  bool leader;
  peer_reduce(key, v, leader);
  if (leader && key >= 0) {
    if (Fixed) {
      unsigned long long* a = static_cast<unsigned long long*>(base) + static_cast<size_t>(key) * stride;
#pragma unroll
      for (int k = 0; k < 7; ++k)
        if (v[k] != 0) atomicAdd(a + k, static_cast<unsigned long long>(v[k]));
    } else {
      double* a = static_cast<double*>(base) + static_cast<size_t>(key) * stride;
#pragma unroll
      for (int k = 0; k < 7; ++k)
        if (v[k] != 0) atomicAdd(a + k, static_cast<double>(v[k]));
    }
  }
  hits = warp_reduce_add(hits);
  clamped = warp_reduce_add(clamped);
  if (Energy) energy = warp_sum_down(energy);
  if (lane_id() == 0) {
    if (hits) atomicAdd(&acc.counters[0], static_cast<unsigned long long>(hits));
    if (clamped) atomicAdd(&acc.counters[2], static_cast<unsigned long long>(clamped));
    if (Energy && energy != 0) atomicAdd(acc.energy, energy);
  }
}

}  // namespace claydem::cuda
