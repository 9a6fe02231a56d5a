// Forces of the CPU backend: sphere positions from the platelet poses, the sphere-sphere pair loop over the half
// Verlet list, the sphere-wall loop over the wall items, and the reduction into platelet forces and torques.
//
// Thread mapping: thread th takes list rows [row_split_[th], row_split_[th+1]) (equal shares of list entries,
// fixed at the rebuild) and an equal contiguous share of the wall items. Each thread accumulates into its own
// per-platelet slice of acc_ (fx fy fz tx ty tz sum|f|); the slices are summed in thread order. No atomics;
// bitwise reproducible for a fixed thread count.
//
// In a row (sphere a) the entries are sorted by the platelet of b, so the reaction on b's platelet is summed in
// registers over each run of equal platelets and written once per run.
#include <omp.h>

#include <algorithm>
#include <cmath>

#include "cpu_backend.hpp"

namespace claydem::cpu {

namespace {

constexpr int kAcc = 7;
constexpr int kParallelPlatelets = 1024;

// Nearest integer for |v| < 2^62 by truncating v +- 1/2: one conversion each way, no libm call (nearbyint is one
// without SSE4.1). It differs from nearbyint only where v is within an ulp of a half, i.e. where the pair is
// half a period apart and out of reach in every image (boxes hold 3 sphere reaches).
inline double round_nearest(double v) {
  return static_cast<double>(static_cast<long long>(v + (v >= 0 ? 0.5 : -0.5)));
}

}  // namespace

void CpuBackend::update_sphere_positions() {
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size());
  const int nS = static_cast<int>(s_plate_.size());
#pragma omp parallel for num_threads(threads_) schedule(static) if (nP >= kParallelPlatelets)
  for (int p = 0; p < nP; ++p) rot_[p] = rotation_matrix(quat_[p]);
  const Mat3* __restrict rot = rot_.data();
  const Vec3* __restrict pos = pos_.data();
  const Vec3* __restrict off = t.offset.data();
  const int* __restrict plate = s_plate_.data();
  const int* __restrict tm = s_tmpl_.data();
  double* __restrict x = s_x_.data();
  double* __restrict y = s_y_.data();
  double* __restrict z = s_z_.data();
  double* __restrict ox = s_ox_.data();
  double* __restrict oy = s_oy_.data();
  double* __restrict oz = s_oz_.data();
#pragma omp parallel for num_threads(threads_) schedule(static) if (nS >= 4096)
  for (int a = 0; a < nS; ++a) {
    const int p = plate[a];
    const Vec3 o = rot[p] * off[tm[a]];
    ox[a] = o.x; oy[a] = o.y; oz[a] = o.z;
    x[a] = pos[p].x + o.x; y[a] = pos[p].y + o.y; z[a] = pos[p].z + o.z;
  }
}

template <bool Periodic, bool Energy>
void CpuBackend::pair_loop(int tid, double* A, long long& inter_out, double& energy_out) const {
  const LawShape shape = law_.shape;
  const LawCoeffs coef[3] = {law_.cls[0], law_.cls[1], law_.cls[2]};
  const double cut = shape.cutoff;
  const Box& box = setup_.box;
  const Vec3 L = box.length();
  // Non-periodic axes get L = 0 (no shift).
  const double Lx = box.periodic[0] ? L.x : 0, Ly = box.periodic[1] ? L.y : 0, Lz = box.periodic[2] ? L.z : 0;
  const double iLx = Lx > 0 ? 1 / Lx : 0, iLy = Ly > 0 ? 1 / Ly : 0, iLz = Lz > 0 ? 1 / Lz : 0;
  const double* __restrict x = s_x_.data();
  const double* __restrict y = s_y_.data();
  const double* __restrict z = s_z_.data();
  const double* __restrict ox = s_ox_.data();
  const double* __restrict oy = s_oy_.data();
  const double* __restrict oz = s_oz_.data();
  const double* __restrict rad = s_rad_.data();
  const unsigned char* __restrict kind = s_kind_.data();
  const int* __restrict plate = s_plate_.data();
  const int* __restrict nbr = nbr_.data();
  const long long* __restrict start = nbr_start_.data();
  long long inter = 0;
  double energy = 0;
  const int a0 = row_split_[tid], a1 = row_split_[tid + 1];
  for (int a = a0; a < a1; ++a) {
    const double xa = x[a], ya = y[a], za = z[a], ra = rad[a];
    const int ka = kind[a];
    double fx = 0, fy = 0, fz = 0, fs = 0;
    // Running sums for the current run of b's platelet.
    int cur = -1;
    double bfx = 0, bfy = 0, bfz = 0, btx = 0, bty = 0, btz = 0, bfs = 0;
    auto flush = [&]() {
      if (cur < 0) return;
      double* B = A + static_cast<size_t>(cur) * kAcc;
      B[0] += bfx; B[1] += bfy; B[2] += bfz; B[3] += btx; B[4] += bty; B[5] += btz; B[6] += bfs;
    };
    const long long e1 = start[a + 1];
    for (long long e = start[a]; e < e1; ++e) {
      const int b = nbr[e];
      double dx = xa - x[b], dy = ya - y[b], dz = za - z[b];
      if (Periodic) {
        dx -= Lx * round_nearest(dx * iLx);
        dy -= Ly * round_nearest(dy * iLy);
        dz -= Lz * round_nearest(dz * iLz);
      }
      const double d2 = dx * dx + dy * dy + dz * dz;
      const double rb = rad[b];
      const double lim = ra + rb + cut;
      if (d2 >= lim * lim) continue;
      const double dist = std::sqrt(d2);
      const double r = dist - ra - rb;
      const LawCoeffs& c = coef[pair_class(ka, kind[b])];
      const double f = law_force(c, shape, r);
      if (Energy) energy += law_energy(c, shape, r);
      ++inter;
      const double s = f / dist;
      const double gx = s * dx, gy = s * dy, gz = s * dz;
      const double af = std::fabs(f);
      fx += gx; fy += gy; fz += gz; fs += af;
      const int pb = plate[b];
      if (pb != cur) {
        flush();
        cur = pb;
        bfx = bfy = bfz = btx = bty = btz = bfs = 0;
      }
      // Reaction on b's platelet, with b's lever arm.
      bfx -= gx; bfy -= gy; bfz -= gz;
      btx -= oy[b] * gz - oz[b] * gy;
      bty -= oz[b] * gx - ox[b] * gz;
      btz -= ox[b] * gy - oy[b] * gx;
      bfs += af;
    }
    flush();
    if (fs != 0.0) {
      double* P = A + static_cast<size_t>(plate[a]) * kAcc;
      P[0] += fx; P[1] += fy; P[2] += fz;
      P[3] += oy[a] * fz - oz[a] * fy;
      P[4] += oz[a] * fx - ox[a] * fz;
      P[5] += ox[a] * fy - oy[a] * fx;
      P[6] += fs;
    }
  }
  inter_out += inter;
  energy_out += energy;
}

template <bool Energy>
void CpuBackend::wall_loop(int tid, double* A, double* WA, long long& pairs_out, double& energy_out) const {
  const PlateletTemplate& t = setup_.tmpl;
  const LawShape shape = law_.shape;
  const double cut = shape.cutoff;
  const long long n = static_cast<long long>(wall_items_.size());
  const long long i0 = n * tid / threads_, i1 = n * (tid + 1) / threads_;
  long long pairs = 0;
  double energy = 0;
  for (long long i = i0; i < i1; ++i) {
    const WallItem it = wall_items_[i];
    const Wall& wl = walls_[it.wall];
    const Vec3 o = rot_[it.plate] * t.offset[it.sphere];
    Vec3 dir;
    const double r = wall_separation(static_cast<int>(wl.type), wl.point, wl.normal, wl.radius, pos_[it.plate] + o,
                                     t.radius[it.sphere], dir);
    if (r >= cut) continue;
    const LawCoeffs& c = law_.cls[wall_class(t.kind[it.sphere])];
    const double f = law_force(c, shape, r);
    if (Energy) energy += law_energy(c, shape, r);
    ++pairs;
    const Vec3 g = f * dir;
    double* P = A + static_cast<size_t>(it.plate) * kAcc;
    P[0] += g.x; P[1] += g.y; P[2] += g.z;
    const Vec3 tq = cross(o, g);
    P[3] += tq.x; P[4] += tq.y; P[5] += tq.z;
    P[6] += std::fabs(f);
    double* W = WA + static_cast<size_t>(it.wall) * 4;
    W[0] -= g.x; W[1] -= g.y; W[2] -= g.z; W[3] += f;
  }
  pairs_out += pairs;
  energy_out += energy;
}

void CpuBackend::evaluate(bool want_energy, double* energy_out) {
  double t0 = omp_get_wtime();
  const bool rb = needs_rebuild();
  double t1 = omp_get_wtime();
  times_.check += t1 - t0;
  if (rb) {
    rebuild();
    t0 = t1;
    t1 = omp_get_wtime();
    times_.rebuild += t1 - t0;
  }
  update_sphere_positions();
  const double t2 = omp_get_wtime();
  times_.positions += t2 - t1;

  const int nP = static_cast<int>(pos_.size());
  const int nW = static_cast<int>(walls_.size());
  const int nWs = std::max(nW, 1);
  const bool periodic = setup_.box.any_periodic();
  long long inter = 0, wpairs = 0;
  double energy = 0, t_pairs_end = t2;
#pragma omp parallel num_threads(threads_) reduction(+ : inter, wpairs, energy)
  {
    // Work is cut into threads_ shares; should the runtime give fewer threads, each takes several shares.
    const int nth = omp_get_num_threads();
    for (int tid = omp_get_thread_num(); tid < threads_; tid += nth) {
      double* A = acc_.data() + static_cast<size_t>(tid) * nP * kAcc;
      std::fill(A, A + static_cast<size_t>(nP) * kAcc, 0.0);
      std::fill(wall_acc_.data() + static_cast<size_t>(tid) * nWs * 4,
                wall_acc_.data() + static_cast<size_t>(tid + 1) * nWs * 4, 0.0);
      if (periodic) {
        if (want_energy) pair_loop<true, true>(tid, A, inter, energy);
        else pair_loop<true, false>(tid, A, inter, energy);
      } else {
        if (want_energy) pair_loop<false, true>(tid, A, inter, energy);
        else pair_loop<false, false>(tid, A, inter, energy);
      }
    }
    if (!wall_items_.empty()) {
#pragma omp barrier
#pragma omp master
      t_pairs_end = omp_get_wtime();
      for (int tid = omp_get_thread_num(); tid < threads_; tid += nth) {
        double* A = acc_.data() + static_cast<size_t>(tid) * nP * kAcc;
        double* WA = wall_acc_.data() + static_cast<size_t>(tid) * nWs * 4;
        if (want_energy) wall_loop<true>(tid, A, WA, wpairs, energy);
        else wall_loop<false>(tid, A, WA, wpairs, energy);
      }
    }
  }
  const double t3 = omp_get_wtime();
  if (wall_items_.empty()) t_pairs_end = t3;
  times_.pairs += t_pairs_end - t2;
  times_.walls += t3 - t_pairs_end;

  // Sum the per-thread accumulators in thread order: deterministic for a fixed thread count.
#pragma omp parallel for num_threads(threads_) schedule(static) if (nP >= kParallelPlatelets)
  for (int p = 0; p < nP; ++p) {
    double v[kAcc] = {0, 0, 0, 0, 0, 0, 0};
    for (int th = 0; th < threads_; ++th) {
      const double* A = acc_.data() + (static_cast<size_t>(th) * nP + p) * kAcc;
      for (int k = 0; k < kAcc; ++k) v[k] += A[k];
    }
    force_[p] = {v[0], v[1], v[2]};
    torque_[p] = {v[3], v[4], v[5]};
    contact_sum_[p] = v[6];
  }
  for (int w = 0; w < nW; ++w) {
    Vec3 f{0, 0, 0};
    double fn = 0;
    for (int th = 0; th < threads_; ++th) {
      const double* WA = wall_acc_.data() + static_cast<size_t>(th) * nWs * 4;
      f += Vec3{WA[w * 4], WA[w * 4 + 1], WA[w * 4 + 2]};
      fn += WA[w * 4 + 3];
    }
    wall_force_[w] = f;
    wall_normal_[w] = fn;
  }
  times_.reduce += omp_get_wtime() - t3;
  interacting_ = inter;
  wall_pairs_ = wpairs;
  if (energy_out) *energy_out = energy;
  forces_valid_ = true;
}

}  // namespace claydem::cpu
