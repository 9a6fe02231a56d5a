// Host/device qualifiers so the same physics compiles under g++ (CPU backend) and nvcc (CUDA backend).
#pragma once
#if defined(__CUDACC__)
#define CLAYDEM_HD __host__ __device__ __forceinline__
#else
#define CLAYDEM_HD inline
#endif
