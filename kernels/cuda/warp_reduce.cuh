// Warp-level helpers shared by the pair kernels. Included only by .cu files.
#pragma once
#include <cuda_runtime.h>

#include "kernels.hpp"

namespace claydem::cuda {

constexpr unsigned kFull = 0xffffffffu;

__device__ __forceinline__ long long to_fixed(double v) { return __double2ll_rn(v * kFixedScale); }

// Sum of v over the lanes whose key equals this lane's; the result is valid in the group's lowest lane,
// which is reported by leader. All 32 lanes must call it.
template <class T, int N>
__device__ __forceinline__ void peer_reduce(int key, T (&v)[N], bool& leader) {
  const int lane = threadIdx.x & 31;
  unsigned peers = __match_any_sync(kFull, key);
  int rank = __popc(peers & ((1u << lane) - 1u));
  leader = rank == 0;
  peers &= ~((2u << lane) - 1u);  // strictly higher lanes of the group (lane 31: none)
  while (__any_sync(kFull, peers != 0)) {
    const int next = __ffs(peers);  // 1-based lane of the next remaining higher peer, 0 if none
#pragma unroll
    for (int k = 0; k < N; ++k) {
      const T o = __shfl_sync(kFull, v[k], (next - 1) & 31);
      if (next) v[k] += o;
    }
    // Lanes at odd rank have been absorbed by their lower neighbour: drop them from every group.
    peers &= __ballot_sync(kFull, !(rank & 1));
    rank >>= 1;
  }
}

// The end of a pair kernel: the lanes that share a key reduce their seven sums into its lowest lane, which adds
// each non-zero one with one atomic to base[key * stride + k] (integer atomics in fixed mode); the warp's hit,
// clamp and energy counts go to the counters. All 32 lanes must call it.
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
  hits = __reduce_add_sync(kFull, hits);
  clamped = __reduce_add_sync(kFull, clamped);
  if (Energy) {
#pragma unroll
    for (int o = 16; o > 0; o >>= 1) energy += __shfl_down_sync(kFull, energy, o);
  }
  if ((threadIdx.x & 31) == 0) {
    if (hits) atomicAdd(&acc.counters[0], static_cast<unsigned long long>(hits));
    if (clamped) atomicAdd(&acc.counters[2], static_cast<unsigned long long>(clamped));
    if (Energy && energy != 0) atomicAdd(acc.energy, energy);
  }
}

}  // namespace claydem::cuda
