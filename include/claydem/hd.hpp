// Host/device qualifiers so the same physics compiles under g++ (CPU backend), nvcc (CUDA backend) and hipcc
// (the same GPU sources for AMD). hipcc defines __HIPCC__ and not __CUDACC__: both are tested, or the shared
// headers would silently become host-only under hipcc.
#pragma once
#if defined(__CUDACC__) || defined(__HIPCC__)
#define CLAYDEM_HD __host__ __device__ __forceinline__
#define CLAYDEM_GPU_COMPILER 1
#else
#define CLAYDEM_HD inline
#endif
