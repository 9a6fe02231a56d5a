// A grow-only device buffer with checked allocation; every live byte is counted so the benchmark can report
// the backend's device memory. Included only by .cu files.
#pragma once
#include <cstddef>
#include <utility>

#include "cuda_check.hpp"

namespace claydem::cuda {

inline std::size_t& device_bytes_counter() {
  static std::size_t bytes = 0;
  return bytes;
}

template <class T>
class DeviceArray {
 public:
  DeviceArray() = default;
  DeviceArray(const DeviceArray&) = delete;
  DeviceArray& operator=(const DeviceArray&) = delete;
  ~DeviceArray() { release(); }

  // Ensures room for n elements; keeps nothing when it has to grow (callers refill).
  void reserve(std::size_t n) {
    if (n <= cap_) return;
    release();
    const std::size_t want = n + n / 8 + 16;  // slack: lists grow a little between rebuilds
    CLAYDEM_CUDA(cudaMalloc(&ptr_, want * sizeof(T)));
    cap_ = want;
    device_bytes_counter() += cap_ * sizeof(T);
  }
  void upload(const T* src, std::size_t n, cudaStream_t s) {
    reserve(n);
    if (n) CLAYDEM_CUDA(cudaMemcpyAsync(ptr_, src, n * sizeof(T), cudaMemcpyHostToDevice, s));
  }
  void download(T* dst, std::size_t n, cudaStream_t s) const {
    if (n) CLAYDEM_CUDA(cudaMemcpyAsync(dst, ptr_, n * sizeof(T), cudaMemcpyDeviceToHost, s));
  }
  T* get() const { return ptr_; }
  void swap(DeviceArray& o) noexcept {
    std::swap(ptr_, o.ptr_);
    std::swap(cap_, o.cap_);
  }
  std::size_t capacity() const { return cap_; }

 private:
  void release() {
    if (ptr_) {
      cudaFree(ptr_);  // not checked: may run during unwinding after a sticky error
      device_bytes_counter() -= cap_ * sizeof(T);
    }
    ptr_ = nullptr;
    cap_ = 0;
  }
  T* ptr_ = nullptr;
  std::size_t cap_ = 0;
};

}  // namespace claydem::cuda
