// Forces of the CPU backend: sphere positions from the platelet poses, the sphere-sphere pair loop over the half
// Verlet list, the sphere-wall loop over the wall items, and the reduction into platelet forces and torques.
//
// Thread mapping: thread th takes list rows [row_split_[th], row_split_[th+1]) (equal shares of list entries,
// fixed at the rebuild) and an equal contiguous share of the wall items. Each thread accumulates into its own
// per-platelet slice of acc_ (fx fy fz tx ty tz sum|f|); the slices are summed in thread order. No atomics;
// bitwise reproducible for a fixed thread count.
//
// In a row (sphere a) the entries are sorted by the platelet of b, so the reaction on b's platelet is summed in
// registers over each run of equal platelets and written once per run. Periodic boxes: each entry carries its
// whole-period shift (fixed at the rebuild), so no rounding is done per pair.
//
// Precision: a separation is formed as ((centre difference - whole-period shift) + lever arm of a) - lever arm
// of b, from the unwrapped platelet centres, as the brute-force oracle forms it, never as a difference of world
// sphere positions: neighbouring centres subtract almost exactly, so the ~0.002 um gaps keep their digits
// whatever the coordinates (world positions of ~20 um would lose ~1e-15 um per pair).
#include <omp.h>

// Square roots here are of sums of squares: errno is never set, so let sqrt be one instruction with no errno branch.
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC optimize("no-math-errno", "simd-cost-model=unlimited")
#endif

#include <algorithm>
#include <cmath>
#include <cstdlib>

#include "cpu_backend.hpp"

namespace claydem::cpu {

namespace {

constexpr int kAcc = 7;
constexpr int kParallelPlatelets = 1024;
constexpr long long kParallelEntries = 20000;

// Law kernels of the pair loop (law_form()). pair_loop calls law_force() behind the cutoff test (any
// exponents; also the energy path); the chunked loop evaluates law_force_65 for every list entry and masks the
// force by the cutoff test, which costs some arithmetic on the ~40% of entries beyond the cutoff but no
// mispredicted branches.
constexpr int kFixed65 = static_cast<int>(LawForm::Fixed65);
constexpr int kFixed65Logistic = static_cast<int>(LawForm::Fixed65Logistic);

// Sums of one sphere's list row: the force on the row's own sphere, and the reaction on the platelet of the
// current run of partners (rows are sorted by the partner's platelet), added to the thread's accumulator A
// once per run.
struct RowSums {
  double fx = 0, fy = 0, fz = 0, fs = 0;
  int cur = -1;
  double b[7] = {0, 0, 0, 0, 0, 0, 0};
  void flush_run(double* A) {
    if (cur < 0) return;
    double* B = A + static_cast<size_t>(cur) * kAcc;
    for (int k = 0; k < 7; ++k) B[k] += b[k];
  }
  // Pair force g (on the row's sphere) with partner platelet pb, partner lever arm ob, |f| = af.
  void add(double* A, int pb, const Sphere4& ob, double gx, double gy, double gz, double af) {
    fx += gx; fy += gy; fz += gz; fs += af;
    if (pb != cur) {
      flush_run(A);
      cur = pb;
      for (double& v : b) v = 0;
    }
    b[0] -= gx; b[1] -= gy; b[2] -= gz;
    b[3] -= ob.y * gz - ob.z * gy;
    b[4] -= ob.z * gx - ob.x * gz;
    b[5] -= ob.x * gy - ob.y * gx;
    b[6] += af;
  }
  // End of the row: the last run, then the own sphere's force and torque (lever arm la) on its platelet.
  void finish(double* A, int plate_a, const Sphere4& la) {
    flush_run(A);
    if (fs == 0.0) return;
    double* P = A + static_cast<size_t>(plate_a) * kAcc;
    P[0] += fx; P[1] += fy; P[2] += fz;
    P[3] += la.y * fz - la.z * fy;
    P[4] += la.z * fx - la.x * fz;
    P[5] += la.x * fy - la.y * fx;
    P[6] += fs;
  }
};

}  // namespace

void CpuBackend::update_sphere_positions() {
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size());
  const int nS = static_cast<int>(s_plate_.size());
#pragma omp parallel for num_threads(threads_) schedule(static) if (nP >= kParallelPlatelets)
  for (int p = 0; p < nP; ++p) rot_[p] = rotation_matrix(quat_[p]);
  const Mat3* __restrict rot = rot_.data();
  const Vec3* __restrict off = t.offset.data();
  const int* __restrict plate = s_plate_.data();
  const int* __restrict tm = s_tmpl_.data();
  const int* __restrict base = offset_base_.data();
  Sphere4* __restrict lv = s_lev_.data();
#pragma omp parallel for num_threads(threads_) schedule(static) if (nS >= 8192)
  for (int a = 0; a < nS; ++a) {
    const Vec3 o = rot[plate[a]] * off[base[plate[a]] + tm[a]];
    lv[a].x = o.x; lv[a].y = o.y; lv[a].z = o.z;
  }
}

template <bool Periodic, bool Energy>
void CpuBackend::pair_loop(int tid, double* A, long long& inter_out, double& energy_out) const {
  const LawShape shape = law_.shape;
  const LawCoeffs coef[3] = {law_.cls[0], law_.cls[1], law_.cls[2]};
  const double cut = shape.cutoff;
  const Vec3* __restrict cen = pos_.data();
  const Sphere4* __restrict lv = s_lev_.data();
  const unsigned char* __restrict kind = s_kind_.data();
  const int* __restrict plate = s_plate_.data();
  const int* __restrict nbr = nbr_.data();
  const unsigned char* __restrict nimg = nbr_img_.data();
  const double* __restrict shift = img_table_.data();
  const long long* __restrict start = nbr_start_.data();
  long long inter = 0;
  double energy = 0;
  const int a0 = row_split_[tid], a1 = row_split_[tid + 1];
  for (int a = a0; a < a1; ++a) {
    const Sphere4 la = lv[a];
    const Vec3 ca = cen[plate[a]];
    const double ra = la.w;
    const int ka = kind[a];
    RowSums row;
    const long long e1 = start[a + 1];
    for (long long e = start[a]; e < e1; ++e) {
      const int b = nbr[e];
      const Sphere4 ob = lv[b];
      const Vec3 cb = cen[plate[b]];
      double dx = ca.x - cb.x, dy = ca.y - cb.y, dz = ca.z - cb.z;
      if (Periodic) {
        const double* sh = shift + 3 * nimg[e];
        dx -= sh[0]; dy -= sh[1]; dz -= sh[2];
      }
      dx = (dx + la.x) - ob.x; dy = (dy + la.y) - ob.y; dz = (dz + la.z) - ob.z;
      const double d2 = dx * dx + dy * dy + dz * dz;
      const double rb = ob.w;
      const double lim = ra + rb + cut;
      if (d2 >= lim * lim) continue;
      const int cls = pair_class(ka, kind[b]);
      const double dist = std::sqrt(d2);
      const double r = dist - ra - rb;
      const double f = law_force(coef[cls], shape, r);
      if (Energy) energy += law_energy(coef[cls], shape, r);
      ++inter;
      const double s = f / dist;
      row.add(A, plate[b], ob, s * dx, s * dy, s * dz, std::fabs(f));
    }
    row.finish(A, plate[a], la);
  }
  inter_out += inter;
  energy_out += energy;
}

namespace {

struct LawParams {
  double aa0, aa1, aa2, ab0, ab1, ab2, bb0, bb1, bb2, cut, r_min, k, r_logistic;
};
LawParams law_params(const LawTable& l) {
  return {l.cls[0].a_alpha, l.cls[1].a_alpha, l.cls[2].a_alpha, l.cls[0].a_beta, l.cls[1].a_beta, l.cls[2].a_beta,
          l.cls[0].B, l.cls[1].B, l.cls[2].B, l.shape.cutoff, l.shape.r_min, l.shape.k, l.shape.r_logistic};
}
struct Pass1In {
  const int* owner;
  const int* nbr;
  const int* plate;
  const Vec3* cen;
  const Sphere4* lev;
  const unsigned char* kind;
  const unsigned char* nimg;
  const double* shift;
};
struct Pass1Out {
  double *s, *af, *dx, *dy, *dz;  // F/dist, |F|, separation vector; per entry of the chunk
};

// Pass 1 of the chunked kernel over entries [e0, e0 + n): independent iterations, written so that the
// compiler vectorises them (gathers of the 32-byte sphere records). Returns the number inside the cutoff.
template <bool Periodic, int Law>
inline __attribute__((always_inline)) long long pass1_body(int n, long long e0, const Pass1In& in,
                                                           const LawParams& lp, const Pass1Out& out) {
  const int* __restrict owner = in.owner + e0;
  const int* __restrict nbr = in.nbr + e0;
  const unsigned char* __restrict nimg = in.nimg + e0;
  const int* __restrict plate = in.plate;
  const Vec3* __restrict cen = in.cen;
  const Sphere4* __restrict lev = in.lev;
  const unsigned char* __restrict kind = in.kind;
  const double* __restrict shift = in.shift;
  double* __restrict os = out.s;
  double* __restrict oaf = out.af;
  double* __restrict odx = out.dx;
  double* __restrict ody = out.dy;
  double* __restrict odz = out.dz;
  long long inter = 0;
  LawShape shape;
  shape.r_min = lp.r_min;
  shape.k = lp.k;
  shape.r_logistic = lp.r_logistic;
#pragma omp simd reduction(+ : inter)
  for (int i = 0; i < n; ++i) {
    const int ia = owner[i], b = nbr[i];
    const int pa = plate[ia], pb = plate[b];
    double dx = cen[pa].x - cen[pb].x, dy = cen[pa].y - cen[pb].y, dz = cen[pa].z - cen[pb].z;
    if (Periodic) {
      const int c = 3 * nimg[i];
      dx -= shift[c]; dy -= shift[c + 1]; dz -= shift[c + 2];
    }
    dx = (dx + lev[ia].x) - lev[b].x; dy = (dy + lev[ia].y) - lev[b].y; dz = (dz + lev[ia].z) - lev[b].z;
    const double ra = lev[ia].w, rb = lev[b].w;
    const double d2 = dx * dx + dy * dy + dz * dz;
    const double lim = ra + rb + lp.cut;
    const int cls = kind[ia] + kind[b];  // = pair_class() for kinds 0 (face) and 1 (edge)
    const bool inside = d2 < lim * lim;
    const double dist = std::sqrt(d2);
    const double ca = cls == 0 ? lp.aa0 : (cls == 1 ? lp.aa1 : lp.aa2);
    const double cb = cls == 0 ? lp.ab0 : (cls == 1 ? lp.ab1 : lp.ab2);
    const double cB = cls == 0 ? lp.bb0 : (cls == 1 ? lp.bb1 : lp.bb2);
    double f = law_force_65<Law == kFixed65Logistic>(ca, cb, cB, shape, dist - ra - rb);
    f = inside ? f : 0.0;
    inter += inside ? 1 : 0;
    os[i] = f / dist;
    oaf[i] = std::fabs(f);
    odx[i] = dx;
    ody[i] = dy;
    odz[i] = dz;
  }
  return inter;
}

// The same pass compiled twice: for the baseline x86-64 ISA and, chosen at run time where the CPU has them,
// for AVX2 + FMA (4-wide double vectors with hardware gathers). FMA rounds differently from separate multiply
// and add, so the two differ in the last bits (far below the 1e-12 of the oracle tests); a given machine
// always takes the same one, so runs stay bitwise reproducible for a fixed thread count.
template <bool Periodic, int Law>
long long pass1_plain(int n, long long e0, const Pass1In& in, const LawParams& lp, const Pass1Out& out) {
  return pass1_body<Periodic, Law>(n, e0, in, lp, out);
}
#if defined(__GNUC__) && defined(__x86_64__)
template <bool Periodic, int Law>
__attribute__((target("avx2,fma"))) long long pass1_avx2(int n, long long e0, const Pass1In& in, const LawParams& lp,
                                                         const Pass1Out& out) {
  return pass1_body<Periodic, Law>(n, e0, in, lp, out);
}
bool have_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") &&
                          !std::getenv("CLAYDEM_CPU_NO_AVX2");
  return yes;
}
#else
template <bool Periodic, int Law>
long long pass1_avx2(int n, long long e0, const Pass1In& in, const LawParams& lp, const Pass1Out& out) {
  return pass1_body<Periodic, Law>(n, e0, in, lp, out);
}
bool have_avx2() { return false; }
#endif

}  // namespace

// The branch-free kernels in two passes over chunks of whole rows. Rows are short (a few entries) and of
// varying length, so a loop per row mispredicts its exit about once per row and the CPU cannot overlap the
// square root and divisions of one row with the next. Pass 1 runs over all entries of the chunk, free of
// data-dependent branches, and leaves per entry the separation vector, F/dist and |F| (0 beyond the cutoff);
// pass 2 walks the rows and does the cheap sums: a's force, and b's force and torque summed over each run of
// equal platelets in registers.
template <bool Periodic, int Law>
void CpuBackend::pair_loop_chunked(int tid, double* A, long long& inter_out) {
  const LawParams lp = law_params(law_);
  const Sphere4* __restrict lv = s_lev_.data();
  const int* __restrict plate = s_plate_.data();
  const int* __restrict nbr = nbr_.data();
  const long long* __restrict start = nbr_start_.data();
  const Pass1In in1{owner_.data(), nbr_.data(), s_plate_.data(), pos_.data(), s_lev_.data(), s_kind_.data(),
                    nbr_img_.data(), img_table_.data()};
  const long long cap = chunk_cap_;
  double* base = scratch_.data() + static_cast<size_t>(tid) * 5 * cap;
  const Pass1Out buf{base, base + cap, base + 2 * cap, base + 3 * cap, base + 4 * cap};
  long long inter = 0;
  int a = row_split_[tid];
  const int a1 = row_split_[tid + 1];
  while (a < a1) {
    const long long e0 = start[a];
    int a_end = a + 1;  // rows [a, a_end): at least one; cap >= the longest row
    while (a_end < a1 && start[a_end + 1] - e0 <= cap) ++a_end;
    const int n = static_cast<int>(start[a_end] - e0);
    // Pass 1.
    inter += have_avx2() ? pass1_avx2<Periodic, Law>(n, e0, in1, lp, buf) : pass1_plain<Periodic, Law>(n, e0, in1, lp, buf);
    // Pass 2.
    for (; a < a_end; ++a) {
      RowSums row;
      const int i1 = static_cast<int>(start[a + 1] - e0);
      for (int i = static_cast<int>(start[a] - e0); i < i1; ++i) {
        const int b = nbr[e0 + i];
        const double sc = buf.s[i];
        row.add(A, plate[b], lv[b], sc * buf.dx[i], sc * buf.dy[i], sc * buf.dz[i], buf.af[i]);
      }
      row.finish(A, plate[a], lv[a]);
    }
  }
  inter_out += inter;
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
    const Vec3 o = rot_[it.plate] * t.offset[offset_base_[it.plate] + it.sphere];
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
  double t2 = omp_get_wtime();
  times_.positions += t2 - t1;
  if (needs_prune()) {
    prune();
    const double t = omp_get_wtime();
    times_.prune += t - t2;
    t2 = t;
  }

  const int nP = static_cast<int>(pos_.size());
  const int nW = static_cast<int>(walls_.size());
  const int nWs = std::max(nW, 1);
  const bool periodic = setup_.box.any_periodic();
  const LawForm law = std::getenv("CLAYDEM_CPU_GENERAL_LAW") ? LawForm::General : law_form(law_);
  long long inter = 0, wpairs = 0;
  double energy = 0, t_pairs_end = t2;
  // Below kParallelEntries list entries and wall items (dilute states) a fork/join costs more than the loops:
  // one thread then takes every share, with the same result.
  const bool parallel = static_cast<long long>(nbr_.size() + wall_items_.size()) >= kParallelEntries;
#pragma omp parallel num_threads(threads_) reduction(+ : inter, wpairs, energy) if (parallel)
  {
    // Work is cut into threads_ shares; should the runtime give fewer threads, each takes several shares.
    const int nth = omp_get_num_threads();
    for (int tid = omp_get_thread_num(); tid < threads_; tid += nth) {
      double* A = acc_.data() + static_cast<size_t>(tid) * nP * kAcc;
      std::fill(A, A + static_cast<size_t>(nP) * kAcc, 0.0);
      std::fill(wall_acc_.data() + static_cast<size_t>(tid) * nWs * 4,
                wall_acc_.data() + static_cast<size_t>(tid + 1) * nWs * 4, 0.0);
      if (want_energy) {
        if (periodic) pair_loop<true, true>(tid, A, inter, energy);
        else pair_loop<false, true>(tid, A, inter, energy);
      } else if (law == LawForm::General) {
        if (periodic) pair_loop<true, false>(tid, A, inter, energy);
        else pair_loop<false, false>(tid, A, inter, energy);
      } else if (law == LawForm::Fixed65) {
        if (periodic) pair_loop_chunked<true, kFixed65>(tid, A, inter);
        else pair_loop_chunked<false, kFixed65>(tid, A, inter);
      } else {
        if (periodic) pair_loop_chunked<true, kFixed65Logistic>(tid, A, inter);
        else pair_loop_chunked<false, kFixed65Logistic>(tid, A, inter);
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
