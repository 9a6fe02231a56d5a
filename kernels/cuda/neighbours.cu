// Neighbour structures, rebuilt when a sphere may have moved half the skin.
//
// broad phase: one block per platelet, threads stride over all other platelets (O(N^2) centre distances,
//   ~13 M checks for the paper's 3628 platelets); a __syncthreads_or gives the platelet's active flag.
// keys/sort: one thread per active sphere computes its cell and the cell's 63-bit Morton code; CUB's radix
//   sort orders spheres by it (stable, so ties keep the active-list order).
// cell ranges: one thread per sorted sphere marks where its cell's run starts and ends (dense grid).
// list: one thread per sorted sphere scans the 27 cells around it and writes a full (both directions)
//   column-major list of spheres of other platelets within radius + radius + cutoff + skin. No atomics on
//   the list itself, so the list is a pure function of the sorted order.
#include "kernels.hpp"
#include "cuda_check.hpp"
#include "warp_reduce.cuh"

namespace claydem::cuda {

namespace {

__device__ __forceinline__ unsigned long long spread3(unsigned v) {
  unsigned long long x = v & 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}
__device__ __forceinline__ unsigned compact3(unsigned long long x) {
  x &= 0x1249249249249249ULL;
  x = (x ^ (x >> 2)) & 0x10c30c30c30c30c3ULL;
  x = (x ^ (x >> 4)) & 0x100f00f00f00f00fULL;
  x = (x ^ (x >> 8)) & 0x1f0000ff0000ffULL;
  x = (x ^ (x >> 16)) & 0x1f00000000ffffULL;
  x = (x ^ (x >> 32)) & 0x1fffffULL;
  return static_cast<unsigned>(x);
}

__device__ __forceinline__ int cell_coord(const GridView& g, int a, double x) {
  int c = static_cast<int>(floor((x - g.origin[a]) / g.cell[a]));
  if (g.periodic[a]) {
    c %= g.ncell[a];
    if (c < 0) c += g.ncell[a];
  } else {
    c = c < 0 ? 0 : (c >= g.ncell[a] ? g.ncell[a] - 1 : c);
  }
  return c;
}

__global__ void k_broad_phase(PlateletsView p, BoxView box, WallsView walls, double plate_reach2,
                              double wall_reach, unsigned char* active, unsigned char* near_wall) {
  const int i = blockIdx.x;
  const Vec3 xi = p.pos[i];
  bool found = false;
  for (int q = threadIdx.x; q < p.n && !found; q += blockDim.x) {
    if (q == i) continue;
    const Vec3 d = box_min_image(box, xi - p.pos[q]);
    found = dot(d, d) < plate_reach2;
  }
  found = __syncthreads_or(found);
  if (threadIdx.x == 0) active[i] = found ? 1 : 0;
  if (threadIdx.x < walls.n) {
    const int w = threadIdx.x;
    Vec3 dir;
    const double sep = wall_separation(walls.type[w], walls.point[w], walls.normal[w], walls.radius[w], xi, 0.0, dir);
    near_wall[static_cast<size_t>(w) * p.n + i] = sep < wall_reach ? 1 : 0;
  }
}

__global__ void k_sphere_keys(PlateletsView p, TemplateView t, const int* active_list, int n, GridView g,
                              unsigned long long* keys, int* vals) {
  const int s = blockIdx.x * blockDim.x + threadIdx.x;
  if (s >= n) return;
  const int a = s / t.n, k = s - a * t.n;
  const int pl = active_list[a];
  const Vec3 x = p.pos[pl] + rotation_matrix(p.quat[pl]) * t.offset[p.offset_base[pl] + k];
  const int cx = cell_coord(g, 0, x.x), cy = cell_coord(g, 1, x.y), cz = cell_coord(g, 2, x.z);
  keys[s] = spread3(cx) | spread3(cy) << 1 | spread3(cz) << 2;
  vals[s] = s;
}

__global__ void k_gather_ids(const int* sorted_vals, const int* active_list, int n, TemplateView t, unsigned* ids) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const int s = sorted_vals[i];
  const int a = s / t.n, k = s - a * t.n;
  ids[i] = static_cast<unsigned>(active_list[a]) << t.bits | static_cast<unsigned>(k);
}

__device__ __forceinline__ int lin_cell(const GridView& g, unsigned long long key) {
  const int cx = compact3(key), cy = compact3(key >> 1), cz = compact3(key >> 2);
  return (cz * g.ncell[1] + cy) * g.ncell[0] + cx;
}

__global__ void k_cell_ranges(const unsigned long long* keys, int n, GridView g, int* start, int* end) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= n) return;
  const unsigned long long k = keys[i];
  if (i == 0 || keys[i - 1] != k) start[lin_cell(g, k)] = i;
  if (i == n - 1 || keys[i + 1] != k) end[lin_cell(g, k)] = i + 1;
}

__global__ void k_build_list(SpheresView sp, const unsigned long long* keys, GridView g, BoxView box, int bits,
                             double reach_extra, int* count, int* nbr, int cap, unsigned long long* counters) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  int found = 0;
  if (i < sp.n) {
    const unsigned long long key = keys[i];
    const int c[3] = {static_cast<int>(compact3(key)), static_cast<int>(compact3(key >> 1)),
                      static_cast<int>(compact3(key >> 2))};
    const unsigned pa = sp.id[i] >> bits;
    const double4_32a A = sp.pos[i];
    const double ra = fabs(A.w);
    int cand[3][3], ncand[3];
    for (int a = 0; a < 3; ++a) {
      ncand[a] = 0;
      for (int d = -1; d <= 1; ++d) {
        int v = c[a] + d;
        if (g.periodic[a]) {
          v = (v + g.ncell[a]) % g.ncell[a];
        } else if (v < 0 || v >= g.ncell[a]) {
          continue;
        }
        bool dup = false;
        for (int k = 0; k < ncand[a]; ++k) dup |= cand[a][k] == v;
        if (!dup) cand[a][ncand[a]++] = v;
      }
    }
    for (int z = 0; z < ncand[2]; ++z)
      for (int y = 0; y < ncand[1]; ++y)
        for (int x = 0; x < ncand[0]; ++x) {
          const int lin = (cand[2][z] * g.ncell[1] + cand[1][y]) * g.ncell[0] + cand[0][x];
          const int st = g.start[lin];
          if (st < 0) continue;
          const int en = g.end[lin];
          for (int j = st; j < en; ++j) {
            if ((sp.id[j] >> bits) == pa) continue;  // never within one platelet (also skips j == i)
            const double4_32a B = sp.pos[j];
            const Vec3 d = box_min_image(box, Vec3{A.x - B.x, A.y - B.y, A.z - B.z});
            const double lim = ra + fabs(B.w) + reach_extra;
            if (dot(d, d) < lim * lim) {
              if (found < cap) nbr[static_cast<size_t>(found) * sp.n + i] = j;
              ++found;
            }
          }
        }
    count[i] = found < cap ? found : cap;
  }
  // Warp-level max and sum before the two global atomics.
  unsigned m = warp_reduce_max(static_cast<unsigned>(found));
  unsigned sum = warp_reduce_add(static_cast<unsigned>(found));
  if (lane_id() == 0) {
    atomicMax(&counters[0], static_cast<unsigned long long>(m));
    atomicAdd(&counters[1], static_cast<unsigned long long>(sum));
  }
}

// One thread per sphere walks its outer list and keeps the entries within reach; the kept entries stay in
// list order, so the pruned list is a deterministic function of the outer list and the positions.
__global__ void k_prune_list(SpheresView outer, BoxView box, double reach_extra, int* count_in, int* nbr_in,
                             unsigned long long* counters) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  int kept = 0;
  if (i < outer.n) {
    const double4_32a A = outer.pos[i];
    const double ra = fabs(A.w);
    const int n = outer.count[i];
    for (int e = 0; e < n; ++e) {
      const int j = outer.nbr[static_cast<size_t>(e) * outer.n + i];
      const double4_32a B = outer.pos[j];
      const Vec3 d = box_min_image(box, Vec3{A.x - B.x, A.y - B.y, A.z - B.z});
      const double lim = ra + fabs(B.w) + reach_extra;
      if (dot(d, d) < lim * lim) nbr_in[static_cast<size_t>(kept++) * outer.n + i] = j;
    }
    count_in[i] = kept;
  }
  const unsigned sum = warp_reduce_add(static_cast<unsigned>(kept));
  if (lane_id() == 0 && sum) atomicAdd(&counters[0], static_cast<unsigned long long>(sum));
}

inline int blocks(long long n, int t) { return static_cast<int>((n + t - 1) / t); }

}  // namespace

void launch_prune_list(const SpheresView& outer, const BoxView& box, double reach_extra, int* count_in, int* nbr_in,
                       unsigned long long* counters, cudaStream_t s) {
  if (outer.n == 0) return;
  k_prune_list<<<blocks(outer.n, 256), 256, 0, s>>>(outer, box, reach_extra, count_in, nbr_in, counters);
  CLAYDEM_CUDA_LAUNCH("k_prune_list");
}

void launch_broad_phase(const PlateletsView& p, const BoxView& box, const WallsView& walls, double plate_reach,
                        double wall_reach, unsigned char* active, unsigned char* near_wall, cudaStream_t s) {
  if (p.n == 0) return;
  k_broad_phase<<<p.n, 128, 0, s>>>(p, box, walls, plate_reach * plate_reach, wall_reach, active, near_wall);
  CLAYDEM_CUDA_LAUNCH("k_broad_phase");
}

void launch_sphere_keys(const PlateletsView& p, const TemplateView& t, const int* active_list, int n,
                        const GridView& g, unsigned long long* keys, int* vals, cudaStream_t s) {
  if (n == 0) return;
  k_sphere_keys<<<blocks(n, 256), 256, 0, s>>>(p, t, active_list, n, g, keys, vals);
  CLAYDEM_CUDA_LAUNCH("k_sphere_keys");
}

void launch_gather_ids(const int* sorted_vals, const int* active_list, int n, const TemplateView& t,
                       unsigned* ids, cudaStream_t s) {
  if (n == 0) return;
  k_gather_ids<<<blocks(n, 256), 256, 0, s>>>(sorted_vals, active_list, n, t, ids);
  CLAYDEM_CUDA_LAUNCH("k_gather_ids");
}

void launch_cell_ranges(const unsigned long long* keys, int n, const GridView& g, int* start, int* end,
                        cudaStream_t s) {
  if (n == 0) return;
  k_cell_ranges<<<blocks(n, 256), 256, 0, s>>>(keys, n, g, start, end);
  CLAYDEM_CUDA_LAUNCH("k_cell_ranges");
}

void launch_build_list(const SpheresView& sp, const unsigned long long* keys, const GridView& g,
                       const BoxView& box, const TemplateView& t, double reach_extra, int* count, int* nbr,
                       int cap, unsigned long long* counters, cudaStream_t s) {
  if (sp.n == 0) return;
  k_build_list<<<blocks(sp.n, 128), 128, 0, s>>>(sp, keys, g, box, t.bits, reach_extra, count, nbr, cap, counters);
  CLAYDEM_CUDA_LAUNCH("k_build_list");
}

}  // namespace claydem::cuda
