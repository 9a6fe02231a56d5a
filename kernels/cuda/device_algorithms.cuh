// Device-wide sort and scan behind one interface: CUB under nvcc, rocPRIM under hipcc. Both follow the same
// two-call protocol: with temp == nullptr the call only sets temp_bytes; then it runs with temp_bytes of temp.
// Included only by .cu files.
#pragma once
#include <cstddef>

#include "gpu_runtime.hpp"

#if defined(__HIPCC__)
#include <rocprim/device/device_radix_sort.hpp>
#include <rocprim/device/device_scan.hpp>
#else
#include <cub/device/device_radix_sort.cuh>
#include <cub/device/device_scan.cuh>
#endif

namespace claydem::gpu {

// Stable ascending sort of (key, value) pairs by bits [begin_bit, end_bit) of the key.
template <class Key, class Value>
cudaError_t sort_pairs(void* temp, std::size_t& temp_bytes, const Key* keys_in, Key* keys_out, const Value* vals_in,
                       Value* vals_out, int n, int begin_bit, int end_bit, cudaStream_t stream) {
#if defined(__HIPCC__)
  return rocprim::radix_sort_pairs(temp, temp_bytes, keys_in, keys_out, vals_in, vals_out, static_cast<std::size_t>(n),
                                   static_cast<unsigned>(begin_bit), static_cast<unsigned>(end_bit), stream);
#else
  return cub::DeviceRadixSort::SortPairs(temp, temp_bytes, keys_in, keys_out, vals_in, vals_out, n, begin_bit, end_bit,
                                         stream);
#endif
}

// out[i] = in[0] + ... + in[i-1], out[0] = 0.
template <class T>
cudaError_t exclusive_sum(void* temp, std::size_t& temp_bytes, const T* in, T* out, int n, cudaStream_t stream) {
#if defined(__HIPCC__)
  return rocprim::exclusive_scan(temp, temp_bytes, in, out, T(0), static_cast<std::size_t>(n), rocprim::plus<T>(), stream);
#else
  return cub::DeviceScan::ExclusiveSum(temp, temp_bytes, in, out, n, stream);
#endif
}

}  // namespace claydem::gpu
