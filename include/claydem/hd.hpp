// Host/device qualifiers so the same physics compiles under g++ (CPU backend), nvcc (CUDA backend) and hipcc
// (the same GPU sources for AMD). hipcc defines __HIPCC__ and not __CUDACC__: both are tested, or the shared
// headers would silently become host-only under hipcc.
#pragma once
#if defined(__CUDACC__)
#define CLAYDEM_HD __host__ __device__ __forceinline__
#elif defined(__HIPCC__)
// hipcc predefines __host__ and __device__ but not __forceinline__ before hip_runtime.h is included.
#define CLAYDEM_HD __host__ __device__ inline __attribute__((always_inline))
#else
#define CLAYDEM_HD inline
#endif
