// Checked CUDA calls: every runtime call goes through CLAYDEM_CUDA(...), which throws with the file, the
// line, the call, CUDA's message and a hint a user can act on. Included only by .cu files.
#pragma once
#include "gpu_runtime.hpp"

#include <stdexcept>
#include <string>

namespace claydem::cuda {

inline const char* cuda_hint(cudaError_t e) {
  switch (e) {
    case cudaErrorMemoryAllocation:
      return "the GPU is out of memory: run fewer platelets, a larger skin-free scene, or the CPU backend";
    case cudaErrorNoDevice:
    case cudaErrorInsufficientDriver:
      return "no usable GPU: check nvidia-smi and the driver, or use --backend cpu";
    case cudaErrorInvalidDeviceFunction:
    case cudaErrorNoKernelImageForDevice:
      return "this build has no code for this GPU: rebuild with -DCMAKE_CUDA_ARCHITECTURES=<its compute capability>";
    case cudaErrorIllegalAddress:
    case cudaErrorLaunchFailure:
      return "a kernel read or wrote out of bounds: the simulation has probably diverged (NaN positions, "
             "platelets far outside the grid); reduce the time step, or run compute-sanitizer";
    case cudaErrorLaunchOutOfResources:
      return "kernel launch asked for too many registers or threads: report this as a bug";
    default:
      return "see the CUDA error above; rerun with CUDA_LAUNCH_BLOCKING=1 to find the failing kernel";
  }
}

[[noreturn]] inline void cuda_fail(cudaError_t e, const char* call, const char* file, int line) {
  throw std::runtime_error(std::string("CUDA error at ") + file + ":" + std::to_string(line) + " in " + call + ": " +
                           cudaGetErrorName(e) + " (" + cudaGetErrorString(e) + "). Hint: " + cuda_hint(e));
}

}  // namespace claydem::cuda

#define CLAYDEM_CUDA(call)                                                                  \
  do {                                                                                      \
    const cudaError_t claydem_err_ = (call);                                                \
    if (claydem_err_ != cudaSuccess) ::claydem::cuda::cuda_fail(claydem_err_, #call, __FILE__, __LINE__); \
  } while (0)

// After a kernel launch: catches bad launch configurations at once (execution errors surface at the next
// checked synchronising call, with its own location).
#define CLAYDEM_CUDA_LAUNCH(name)                                                           \
  do {                                                                                      \
    const cudaError_t claydem_err_ = cudaGetLastError();                                    \
    if (claydem_err_ != cudaSuccess) ::claydem::cuda::cuda_fail(claydem_err_, "launch of " name, __FILE__, __LINE__); \
  } while (0)
