// Per-step sphere positions, the pair-force kernel and the wall kernel.
//
// positions: one thread per active sphere (Morton order) forms pos + R * offset from its platelet's pose
//   and its template variant's offsets; w carries the radius, negative for edge spheres.
// pair forces: one thread per active sphere walks its full neighbour list (column-major, so each step of
//   the walk is one coalesced load across the warp) and sums the force on its own sphere only; there is no
//   scattered write for the partner. Torque = lever arm x summed force. The seven per-sphere values are
//   then reduced over the lanes of the warp that share a platelet (__match_any_sync + a log-step shuffle
//   tree), and only the lowest lane of each group touches global memory, with one atomic per value.
//   Fixed mode: every pair force is rounded to 64-bit fixed point (2^-38 nN) before it is summed and the
//   torque is formed from the exact integer sum, so every sum is an integer sum: bitwise identical whatever
//   the neighbour order, the sphere order or the order of the atomics. Atomic mode: the same reduction in
//   double with double atomics, which are order dependent (last-bit run-to-run spread).
//   Mixed precision: the relative vector is formed in double (coordinates of ~20 um against separations of
//   ~0.002 um), the distance, the law and the force direction in float.
// walls (step_parts.cuh, shared with the rigid path's fused step): one block per (wall, platelet-near-the-wall)
//   item; threads stride over the template spheres, screened in the platelet's frame, then shuffle trees (skipped by
//   a warp without a hit) and thread 0's sum, which adds once to the platelet and once to the wall (fixed or double
//   like the pairs).
#include <cstdlib>
#include <string>
#include <type_traits>

#include "cuda_check.hpp"
#include "kernels.hpp"
#include "warp_reduce.cuh"
#include "step_parts.cuh"

namespace claydem::cuda {

namespace {


__global__ void k_sphere_positions(SpheresView sp, PlateletsView p, TemplateView t) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  if (i >= sp.n) return;
  const unsigned id = sp.id[i];
  const int pl = static_cast<int>(id >> t.bits), k = static_cast<int>(id & ((1u << t.bits) - 1));
  const Vec3 o = p.rot[pl] * t.offset[p.offset_base[pl] + k];
  const Vec3 x = p.pos[pl];
  const double r = t.radius[k];
  sp.pos[i] = make_double4_32a(x.x + o.x, x.y + o.y, x.z + o.z, t.kind[k] == kEdge ? -r : r);
}


// Mixed precision: the law's table in float (force_law.hpp, law_table_as<float>), evaluated by the same
// law_force_t as every other path.
using LawF = LawTableT<float>;

// Law: a LawForm (force_law.hpp): law_force, or law_force_65 without / with the logistic term (double only).
template <bool Mixed, bool Fixed, bool Energy, bool Periodic, int Law>
__global__ void __launch_bounds__(256) k_pair_forces(SpheresView sp, PlateletsView p, TemplateView t, BoxView box,
                                                     LawTable law, LawF lf, AccView acc) {
  const int i = blockIdx.x * blockDim.x + threadIdx.x;
  using Acc = typename std::conditional<Fixed, long long, double>::type;
  Acc v[7] = {0, 0, 0, 0, 0, 0, 0};
  unsigned hits = 0, clamped = 0;
  double energy = 0;
  int key = -1;
  if (i < sp.n) {
    const unsigned id = sp.id[i];
    const int pl = static_cast<int>(id >> t.bits), tk = static_cast<int>(id & ((1u << t.bits) - 1));
    key = pl;
    const double4_32a A = sp.pos[i];
    const double ra = fabs(A.w);
    const int ka = A.w < 0 ? kEdge : kFace;
    const double cut = law.shape.cutoff;
    const int n = sp.count[i];
    double fx = 0, fy = 0, fz = 0, fs = 0;
    long long ix = 0, iy = 0, iz = 0, is = 0;
    for (int e = 0; e < n; ++e) {
      const int j = sp.nbr[static_cast<size_t>(e) * sp.n + i];
      const double4_32a B = sp.pos[j];
      Vec3 d{A.x - B.x, A.y - B.y, A.z - B.z};
      if (Periodic) d = box_min_image(box, d);
      const double d2 = d.x * d.x + d.y * d.y + d.z * d.z;
      const double rb = fabs(B.w);
      const double lim = ra + rb + cut;
      if (d2 >= lim * lim) continue;
      const int cls = pair_class(ka, B.w < 0 ? kEdge : kFace);
      ++hits;
      double gx, gy, gz, af;
      if (!Mixed && Law != static_cast<int>(LawForm::General)) {
        // Exponents 6 and 5 at compile time, coefficients picked by value (no indexed parameter array), and
        // one reciprocal square root for both the distance and the direction.
        const double inv_d = rsqrt(d2);
        const double dist = d2 * inv_d;
        const double r = dist - ra - rb;
        clamped += r < law.shape.r_min;
        const double f = law_force_t<static_cast<LawForm>(Law)>(law.pair_coeffs(cls), law.shape, r);
        const double s = f * inv_d;
        gx = s * d.x; gy = s * d.y; gz = s * d.z;
        af = fabs(f);
        if (Energy) energy += 0.5 * law_energy(law.cls[cls], law.shape, r);
      } else if (Mixed) {
        const float dist = sqrtf(static_cast<float>(d2));
        const float r = dist - static_cast<float>(ra + rb);
        clamped += r < lf.shape.r_min;
        const float f = law_force_t<LawForm::General>(lf.pair_coeffs(cls), lf.shape, r);
        const float s = f / dist;
        gx = s * static_cast<float>(d.x); gy = s * static_cast<float>(d.y); gz = s * static_cast<float>(d.z);
        af = fabsf(f);
        if (Energy) energy += 0.5 * law_energy(law.cls[cls], law.shape, static_cast<double>(r));
      } else {
        const double dist = sqrt(d2);
        const double r = dist - ra - rb;
        clamped += r < law.shape.r_min;
        const double f = law_force_t<LawForm::General>(law.cls[cls], law.shape, r);
        const double s = f / dist;
        gx = s * d.x; gy = s * d.y; gz = s * d.z;
        af = fabs(f);
        if (Energy) energy += 0.5 * law_energy(law.cls[cls], law.shape, r);
      }
      if (Fixed) {
        ix += to_fixed(gx); iy += to_fixed(gy); iz += to_fixed(gz); is += to_fixed(af);
      } else {
        fx += gx; fy += gy; fz += gz;
      }
      fs += af;
    }
    if (Fixed) {
      fx = ix * kFixedInv; fy = iy * kFixedInv; fz = iz * kFixedInv;
      if (!(fs < kFixedLimit)) atomicAdd(&acc.counters[3], 1ull);  // rare: a row at the clamp
    }
    const Vec3 o = p.rot[pl] * t.offset[p.offset_base[pl] + tk];
    const double tx = o.y * fz - o.z * fy, ty = o.z * fx - o.x * fz, tz = o.x * fy - o.y * fx;
    if (Fixed) {
      v[0] = ix; v[1] = iy; v[2] = iz; v[3] = to_fixed(tx); v[4] = to_fixed(ty); v[5] = to_fixed(tz); v[6] = is;
    } else {
      v[0] = fx; v[1] = fy; v[2] = fz; v[3] = tx; v[4] = ty; v[5] = tz; v[6] = fs;
    }
  }
  // A sphere with no hit contributes zeros; it still takes part in its group's reduction.
  commit_warp_sums<Fixed, Energy>(key, v, acc.plate, kAccStride, hits, clamped, energy, acc);
}

template <bool Fixed, bool Energy>
__global__ void __launch_bounds__(kWallThreads) k_wall_forces(const int2* items, int n_items, PlateletsView p,
                                                              TemplateView t, const WallsView* walls_dev,
                                                              LawTable law, AccView acc) {
  if (static_cast<int>(blockIdx.x) >= n_items) return;  // the whole block leaves together
  wall_item_forces<Fixed, Energy>(blockIdx.x, items, p, t, walls_dev, law, acc);
}

inline int blocks(long long n, int t) { return static_cast<int>((n + t - 1) / t); }

template <bool Mixed, bool Fixed, bool Energy, int Law>
void pair_dispatch_law(const SpheresView& sp, const PlateletsView& p, const TemplateView& t, const BoxView& box,
                       const LawTable& law, const LawF& lf, const AccView& acc, cudaStream_t s) {
  if (box.any)
    k_pair_forces<Mixed, Fixed, Energy, true, Law><<<blocks(sp.n, 256), 256, 0, s>>>(sp, p, t, box, law, lf, acc);
  else
    k_pair_forces<Mixed, Fixed, Energy, false, Law><<<blocks(sp.n, 256), 256, 0, s>>>(sp, p, t, box, law, lf, acc);
  CLAYDEM_CUDA_LAUNCH("k_pair_forces");
}

template <bool Mixed, bool Fixed, bool Energy>
void pair_dispatch(const SpheresView& sp, const PlateletsView& p, const TemplateView& t, const BoxView& box,
                   const LawTable& law, LawForm form, const LawF& lf, const AccView& acc, cudaStream_t s) {
  constexpr int kGeneral = static_cast<int>(LawForm::General);
  if constexpr (Mixed) {
    pair_dispatch_law<Mixed, Fixed, Energy, kGeneral>(sp, p, t, box, law, lf, acc, s);
  } else {
    switch (form) {
      case LawForm::Fixed65Logistic:
        pair_dispatch_law<Mixed, Fixed, Energy, static_cast<int>(LawForm::Fixed65Logistic)>(sp, p, t, box, law, lf, acc, s);
        break;
      case LawForm::Fixed65:
        pair_dispatch_law<Mixed, Fixed, Energy, static_cast<int>(LawForm::Fixed65)>(sp, p, t, box, law, lf, acc, s);
        break;
      default:
        pair_dispatch_law<Mixed, Fixed, Energy, kGeneral>(sp, p, t, box, law, lf, acc, s);
    }
  }
}

}  // namespace

void launch_sphere_positions(const SpheresView& sp, const PlateletsView& p, const TemplateView& t, cudaStream_t s) {
  if (sp.n == 0) return;
  k_sphere_positions<<<blocks(sp.n, 256), 256, 0, s>>>(sp, p, t);
  CLAYDEM_CUDA_LAUNCH("k_sphere_positions");
}

void launch_pair_forces(const SpheresView& sp, const PlateletsView& p, const TemplateView& t, const BoxView& box,
                        const LawTable& law, LawForm form, const AccView& acc, bool mixed, bool fixed, bool energy,
                        cudaStream_t s) {
  if (sp.n == 0) return;
  const LawF lf = law_table_as<float>(law);
  if (mixed) {
    if (fixed) energy ? pair_dispatch<true, true, true>(sp, p, t, box, law, form, lf, acc, s)
                      : pair_dispatch<true, true, false>(sp, p, t, box, law, form, lf, acc, s);
    else energy ? pair_dispatch<true, false, true>(sp, p, t, box, law, form, lf, acc, s)
                : pair_dispatch<true, false, false>(sp, p, t, box, law, form, lf, acc, s);
  } else {
    if (fixed) energy ? pair_dispatch<false, true, true>(sp, p, t, box, law, form, lf, acc, s)
                      : pair_dispatch<false, true, false>(sp, p, t, box, law, form, lf, acc, s);
    else energy ? pair_dispatch<false, false, true>(sp, p, t, box, law, form, lf, acc, s)
                : pair_dispatch<false, false, false>(sp, p, t, box, law, form, lf, acc, s);
  }
}

void launch_wall_forces(const int2* items, int n_items, const PlateletsView& p, const TemplateView& t,
                        const WallsView* walls, const LawTable& law, const AccView& acc, bool fixed, bool energy,
                        cudaStream_t s) {
  if (n_items == 0) return;
  const int threads = kWallThreads, nb = n_items;
  if (fixed) {
    if (energy) k_wall_forces<true, true><<<nb, threads, 0, s>>>(items, n_items, p, t, walls, law, acc);
    else k_wall_forces<true, false><<<nb, threads, 0, s>>>(items, n_items, p, t, walls, law, acc);
  } else {
    if (energy) k_wall_forces<false, true><<<nb, threads, 0, s>>>(items, n_items, p, t, walls, law, acc);
    else k_wall_forces<false, false><<<nb, threads, 0, s>>>(items, n_items, p, t, walls, law, acc);
  }
  CLAYDEM_CUDA_LAUNCH("k_wall_forces");
}

}  // namespace claydem::cuda
