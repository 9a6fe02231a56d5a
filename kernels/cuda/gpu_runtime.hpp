// The GPU runtime as the kernels and the backend call it, for nvcc (CUDA) and hipcc (HIP, AMD). The sources are
// written against the CUDA runtime's names; under hipcc this header maps the ones they use onto HIP's, and gives
// the two calls whose signatures differ (graph instantiate / update) one form. Nothing else in kernels/cuda names
// a HIP or CUDA header. Warp-level operations: warp_reduce.cuh; sort and scan: device_algorithms.cuh.
// Included only by .cu files.
#pragma once

#if defined(__HIPCC__)
#include <hip/hip_runtime.h>

#define CLAYDEM_GPU_HIP 1
// Types.
using cudaError_t = hipError_t;
using cudaStream_t = hipStream_t;
using cudaEvent_t = hipEvent_t;
using cudaGraph_t = hipGraph_t;
using cudaGraphExec_t = hipGraphExec_t;
using cudaDeviceProp = hipDeviceProp_t;
// Constants.
#define cudaSuccess hipSuccess
#define cudaErrorMemoryAllocation hipErrorOutOfMemory
#define cudaErrorNoDevice hipErrorNoDevice
#define cudaErrorInsufficientDriver hipErrorInsufficientDriver
#define cudaErrorInvalidDeviceFunction hipErrorInvalidDeviceFunction
#define cudaErrorNoKernelImageForDevice hipErrorNoBinaryForGpu
#define cudaErrorIllegalAddress hipErrorIllegalAddress
#define cudaErrorLaunchFailure hipErrorLaunchFailure
#define cudaErrorLaunchOutOfResources hipErrorLaunchOutOfResources
#define cudaMemcpyHostToDevice hipMemcpyHostToDevice
#define cudaMemcpyDeviceToHost hipMemcpyDeviceToHost
#define cudaMemcpyDeviceToDevice hipMemcpyDeviceToDevice
#define cudaStreamNonBlocking hipStreamNonBlocking
#define cudaStreamCaptureModeThreadLocal hipStreamCaptureModeThreadLocal
// Calls with the same arguments.
#define cudaGetErrorName hipGetErrorName
#define cudaGetErrorString hipGetErrorString
#define cudaGetLastError hipGetLastError
#define cudaGetDeviceCount hipGetDeviceCount
#define cudaGetDevice hipGetDevice
#define cudaSetDevice hipSetDevice
#define cudaGetDeviceProperties hipGetDeviceProperties
#define cudaMemGetInfo hipMemGetInfo
#define cudaMalloc hipMalloc
#define cudaFree hipFree
#define cudaMallocHost hipHostMalloc
#define cudaFreeHost hipHostFree
#define cudaMemcpy hipMemcpy
#define cudaMemcpyAsync hipMemcpyAsync
#define cudaMemset hipMemset
#define cudaMemsetAsync hipMemsetAsync
#define cudaStreamCreateWithFlags hipStreamCreateWithFlags
#define cudaStreamDestroy hipStreamDestroy
#define cudaStreamSynchronize hipStreamSynchronize
#define cudaStreamBeginCapture hipStreamBeginCapture
#define cudaStreamEndCapture hipStreamEndCapture
#define cudaEventCreate hipEventCreate
#define cudaEventDestroy hipEventDestroy
#define cudaEventRecord hipEventRecord
#define cudaEventSynchronize hipEventSynchronize
#define cudaEventElapsedTime hipEventElapsedTime
#define cudaGraphDestroy hipGraphDestroy
#define cudaGraphExecDestroy hipGraphExecDestroy
#define cudaGraphLaunch hipGraphLaunch

// CUDA 13's 32-byte aligned double4 (HIP has none of that name).
struct alignas(32) double4_32a {
  double x, y, z, w;
};
__host__ __device__ inline double4_32a make_double4_32a(double x, double y, double z, double w) { return {x, y, z, w}; }

#else
#include <cuda_runtime.h>
#endif

namespace claydem::cuda {
// Lanes of a warp: 32 on NVIDIA; 64 on AMD CDNA (gfx9 wavefronts, the targets the HIP build compiles for). Host
// code (launch sizes of the warp-per-item kernels) and device code use the same value.
#if defined(__HIPCC__)
constexpr int kWarpSize = 64;
#if defined(__AMDGCN_WAVEFRONT_SIZE)
static_assert(__AMDGCN_WAVEFRONT_SIZE == kWarpSize, "HIP build: compile for wave64 targets (gfx9, e.g. gfx90a)");
#endif
#else
constexpr int kWarpSize = 32;
#endif
}  // namespace claydem::cuda

namespace claydem::gpu {

// Instantiates a captured graph; returns the runtime's status.
inline cudaError_t graph_instantiate(cudaGraphExec_t* exec, cudaGraph_t graph) {
#if defined(__HIPCC__)
  return hipGraphInstantiate(exec, graph, nullptr, nullptr, 0);
#else
  return cudaGraphInstantiate(exec, graph, 0);
#endif
}

// Updates an instantiated graph in place from a graph of the same topology; false when that is not possible
// (the caller instantiates anew).
inline bool graph_exec_update(cudaGraphExec_t exec, cudaGraph_t graph) {
#if defined(__HIPCC__)
  hipGraphNode_t error_node = nullptr;
  hipGraphExecUpdateResult result;
  return hipGraphExecUpdate(exec, graph, &error_node, &result) == hipSuccess;
#else
  cudaGraphExecUpdateResultInfo info;
  return cudaGraphExecUpdate(exec, graph, &info) == cudaSuccess;
#endif
}

}  // namespace claydem::gpu
