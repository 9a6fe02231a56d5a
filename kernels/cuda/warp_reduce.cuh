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

}  // namespace claydem::cuda
