// Forces of the CPU backend: per platelet pair the sum over its template pairs in i's body frame
// (rigid_pairs.hpp), the sphere-wall loop over the wall items, and the reduction into platelet forces and
// torques.
//
// Thread mapping: thread th takes platelet pairs [pair_split_[th], pair_split_[th+1]) (equal shares of list
// entries, fixed at the rebuild) and an equal contiguous share of the wall items. Each thread accumulates into
// its own per-platelet slice of acc_ (fx fy fz tx ty tz sum|f|); the slices are summed in thread order. No
// atomics; bitwise reproducible for a fixed thread count. A pair's own sum does not depend on the thread count
// at all, and its pruning decisions depend only on its relative pose.
//
// Per pair: R, t once; per entry d = o_a - (R o_b + t) from the two template records, the law, and the sums
// F += g, tau += o_a x g in registers; at the end F and tau turn to world frame with R_i, and j receives -F and
// R_i partner_torque(tau, F, t). Nothing per sphere is formed in world coordinates, and the separation carries
// no large coordinates (t is the centre difference, formed from the unwrapped centres and the pair's whole
// periodic shift), so the ~0.002 um gaps keep their digits whatever the position of the sample.
#include <omp.h>

// Square roots here are of sums of squares: errno is never set, so let sqrt be one instruction with no errno
// branch. (CMakeLists.txt also compiles this file with -fno-math-errno -fno-trapping-math: without them the
// masked kernel below is not if-converted, so not vectorised.)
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

constexpr int kGeneral = static_cast<int>(LawForm::General);
constexpr int kFixed65 = static_cast<int>(LawForm::Fixed65);
constexpr int kFixed65Logistic = static_cast<int>(LawForm::Fixed65Logistic);

// Sums of one platelet pair, in i's frame.
struct PairSums {
  double fx = 0, fy = 0, fz = 0, tx = 0, ty = 0, tz = 0, fs = 0;
  long long inter = 0, clamped = 0;
};

// The entries [0, n) of one pair with the law of exponents 6 and 5 (LawForm Law), free of data-dependent
// branches so that the compiler vectorises it (gathers of the 32-byte template records): the force is masked
// by the cutoff test, which costs some arithmetic on entries beyond the cutoff but no mispredicted branches.
template <int Law>
inline __attribute__((always_inline)) void pair_body(int n, const std::uint16_t* __restrict ea,
                                                     const std::uint16_t* __restrict eb, const Sphere4* __restrict A,
                                                     const Sphere4* __restrict B, const RelPose& P,
                                                     const LawTable& law_in, PairSums& out) {
  const double R0 = P.R.m[0], R1 = P.R.m[1], R2 = P.R.m[2], R3 = P.R.m[3], R4 = P.R.m[4], R5 = P.R.m[5],
               R6 = P.R.m[6], R7 = P.R.m[7], R8 = P.R.m[8];
  const double t0 = P.t.x, t1 = P.t.y, t2 = P.t.z;
  // The shape and the pair classes' coefficients in scalar locals, selected per entry by value without loads
  // under a condition (if-conversion). Written out rather than through LawTable::pair_coeffs: that form gives the
  // same values, but GCC 12 then vectorises this loop's remainder in fewer instantiations (-fopt-info-vec-optimized:
  // 11 vectorised loops in this file instead of 13).
  LawShape shape;
  shape.r_min = law_in.shape.r_min;
  shape.k = law_in.shape.k;
  shape.r_logistic = law_in.shape.r_logistic;
  const LawCoeffs* k = law_in.cls;
  const double aa0 = k[0].a_alpha, aa1 = k[1].a_alpha, aa2 = k[2].a_alpha, ab0 = k[0].a_beta, ab1 = k[1].a_beta,
               ab2 = k[2].a_beta, bb0 = k[0].B, bb1 = k[1].B, bb2 = k[2].B;
  const double cut = law_in.shape.cutoff, r_min = law_in.shape.r_min;
  double fx = 0, fy = 0, fz = 0, tx = 0, ty = 0, tz = 0, fs = 0;
  long long inter = 0, clamped = 0;
#pragma omp simd reduction(+ : fx, fy, fz, tx, ty, tz, fs, inter, clamped)
  for (int e = 0; e < n; ++e) {
    const int ia = ea[e], ib = eb[e];
    const double ax = A[ia].x, ay = A[ia].y, az = A[ia].z, aw = A[ia].w;
    const double bx = B[ib].x, by = B[ib].y, bz = B[ib].z, bw = B[ib].w;
    const double dx = ax - (((R0 * bx + R1 * by) + R2 * bz) + t0);
    const double dy = ay - (((R3 * bx + R4 * by) + R5 * bz) + t1);
    const double dz = az - (((R6 * bx + R7 * by) + R8 * bz) + t2);
    const double ra = std::fabs(aw), rb = std::fabs(bw);
    const int cls = (aw < 0 ? 1 : 0) + (bw < 0 ? 1 : 0);  // = pair_class() of the kinds (edge: w < 0)
    const double d2 = dx * dx + dy * dy + dz * dz;
    const double lim = ra + rb + cut;
    const bool inside = d2 < lim * lim;
    const double dist = std::sqrt(d2);
    const double r = dist - ra - rb;
    const double ca = cls == 0 ? aa0 : (cls == 1 ? aa1 : aa2);  // = select_pair_class (LawTable::pair_coeffs)
    const double cb = cls == 0 ? ab0 : (cls == 1 ? ab1 : ab2);
    const double cB = cls == 0 ? bb0 : (cls == 1 ? bb1 : bb2);
    double f = law_force_65<Law == kFixed65Logistic>(ca, cb, cB, shape, r);  // law_force_t<Fixed65...>
    f = inside ? f : 0.0;
    inter += inside ? 1 : 0;
    clamped += (inside & (r < r_min)) ? 1 : 0;
    const double s = f / dist;
    const double gx = s * dx, gy = s * dy, gz = s * dz;
    fx += gx; fy += gy; fz += gz;
    tx += ay * gz - az * gy;
    ty += az * gx - ax * gz;
    tz += ax * gy - ay * gx;
    fs += std::fabs(f);
  }
  out.fx += fx; out.fy += fy; out.fz += fz;
  out.tx += tx; out.ty += ty; out.tz += tz;
  out.fs += fs;
  out.inter += inter;
  out.clamped += clamped;
}

// The same body compiled twice: for the baseline x86-64 ISA and, chosen at run time where the CPU has them, for
// AVX2 + FMA (4-wide double vectors with hardware gathers). FMA rounds differently from separate multiply and
// add, so the two differ in the last bits (far below the 1e-12 of the oracle tests); a given machine always
// takes the same one, so runs stay bitwise reproducible for a fixed thread count.
template <int Law>
void pair_plain(int n, const std::uint16_t* ea, const std::uint16_t* eb, const Sphere4* A, const Sphere4* B,
                const RelPose& P, const LawTable& law, PairSums& out) {
  pair_body<Law>(n, ea, eb, A, B, P, law, out);
}
#if defined(__GNUC__) && defined(__x86_64__)
template <int Law>
__attribute__((target("avx2,fma"))) void pair_avx2(int n, const std::uint16_t* ea, const std::uint16_t* eb,
                                                   const Sphere4* A, const Sphere4* B, const RelPose& P,
                                                   const LawTable& law, PairSums& out) {
  pair_body<Law>(n, ea, eb, A, B, P, law, out);
}
}  // namespace
bool cpu_has_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return yes;
}
namespace {
// And for AVX-512 (8-wide vectors, masked gathers) where the CPU has it.
template <int Law>
__attribute__((target("avx512f,avx512dq,avx512vl,avx2,fma,prefer-vector-width=512"))) void pair_avx512(
    int n, const std::uint16_t* ea, const std::uint16_t* eb, const Sphere4* A, const Sphere4* B, const RelPose& P,
    const LawTable& law, PairSums& out) {
  pair_body<Law>(n, ea, eb, A, B, P, law, out);
}
}  // namespace
bool cpu_has_avx512() {
  static const bool yes = cpu_has_avx2() && __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512dq") &&
                          __builtin_cpu_supports("avx512vl");
  return yes;
}
namespace {
#else
template <int Law>
void pair_avx512(int n, const std::uint16_t* ea, const std::uint16_t* eb, const Sphere4* A, const Sphere4* B,
                 const RelPose& P, const LawTable& law, PairSums& out) {
  pair_body<Law>(n, ea, eb, A, B, P, law, out);
}
}  // namespace
bool cpu_has_avx512() { return false; }
namespace {
template <int Law>
void pair_avx2(int n, const std::uint16_t* ea, const std::uint16_t* eb, const Sphere4* A, const Sphere4* B,
               const RelPose& P, const LawTable& law, PairSums& out) {
  pair_body<Law>(n, ea, eb, A, B, P, law, out);
}
}  // namespace
bool cpu_has_avx2() { return false; }
namespace {
#endif

// Any exponents (law_force behind the cutoff test; the shared sphere_pair_force of rigid_pairs.hpp), and the
// energy path (law_energy as well).
template <bool Energy>
void pair_general(int n, const std::uint16_t* ea, const std::uint16_t* eb, const Sphere4* A, const Sphere4* B,
                  const RelPose& P, const LawTable& law, PairSums& out, double& energy) {
  for (int e = 0; e < n; ++e) {
    const Sphere4 sa = A[ea[e]], sb = B[eb[e]];
    const Vec3 oa{sa.x, sa.y, sa.z};
    Vec3 lever;
    const Vec3 d = pair_separation(P, oa, Vec3{sb.x, sb.y, sb.z}, lever);
    const double ra = std::fabs(sa.w), rb = std::fabs(sb.w);
    const LawCoeffs c = law.pair_coeffs(pair_class(sa.w < 0 ? kEdge : kFace, sb.w < 0 ? kEdge : kFace));
    Vec3 g;
    double f_abs;
    bool clamped = false;
    if (!sphere_pair_force<kGeneral>(d, ra, rb, c, law.shape, g, f_abs, clamped)) continue;
    if (Energy) energy += law_energy(c, law.shape, std::sqrt(dot(d, d)) - ra - rb);
    ++out.inter;
    out.clamped += clamped;
    out.fx += g.x; out.fy += g.y; out.fz += g.z;
    const Vec3 tq = cross(oa, g);
    out.tx += tq.x; out.ty += tq.y; out.tz += tq.z;
    out.fs += f_abs;
  }
}

// A pair's sums in i's frame to the thread's accumulator: world frame by R_i; j gets the reaction.
inline void add_pair(double* acc, const Mat3& Ri, int i, int j, const Vec3& t, const PairSums& s) {
  if (s.fs == 0.0) return;
  const Vec3 F{s.fx, s.fy, s.fz}, T{s.tx, s.ty, s.tz};
  const Vec3 Fw = Ri * F, Tiw = Ri * T, Tjw = Ri * partner_torque(T, F, t);
  double* I = acc + static_cast<size_t>(i) * kAcc;
  double* J = acc + static_cast<size_t>(j) * kAcc;
  I[0] += Fw.x; I[1] += Fw.y; I[2] += Fw.z;
  I[3] += Tiw.x; I[4] += Tiw.y; I[5] += Tiw.z;
  I[6] += s.fs;
  J[0] -= Fw.x; J[1] -= Fw.y; J[2] -= Fw.z;
  J[3] += Tjw.x; J[4] += Tjw.y; J[5] += Tjw.z;
  J[6] += s.fs;
}

}  // namespace

template <int Law>
void CpuBackend::pair_loop(int tid, double* acc, long long& inter_out, long long& clamped_out) {
  const double inner = kInnerSkinFraction * setup_.neighbours.skin;
  const double R = setup_.tmpl.bounding_radius;
  const bool avx2 = simd_ == Simd::Avx2, avx512 = simd_ == Simd::Avx512;
  long long inter = 0, clamped = 0;
  double unused_energy = 0;
  for (int k = pair_split_[tid]; k < pair_split_[tid + 1]; ++k) {
    const PlatePair& pp = pairs_[k];
    if (pp.n_outer == 0) continue;
    const RelPose& P = pose_[k];
    if (pruning_ && relative_motion_bound(pp.prune_q, pp.prune_t, rel_q_[k], P.t, R) >= inner) prune_pair(k, P);
    const std::uint16_t* ea = (pruning_ ? prn_a_.data() : ent_a_.data()) + pp.start;
    const std::uint16_t* eb = (pruning_ ? prn_b_.data() : ent_b_.data()) + pp.start;
    const int n = pruning_ ? pp.n_pruned : pp.n_outer;
    const Sphere4* A = tmpl4_.data() + offset_base_[pp.i];
    const Sphere4* B = tmpl4_.data() + offset_base_[pp.j];
    PairSums s;
    if (Law == kGeneral) pair_general<false>(n, ea, eb, A, B, P, law_, s, unused_energy);
    else if (avx512) pair_avx512<Law>(n, ea, eb, A, B, P, law_, s);
    else if (avx2) pair_avx2<Law>(n, ea, eb, A, B, P, law_, s);
    else pair_plain<Law>(n, ea, eb, A, B, P, law_, s);
    add_pair(acc, rot_[pp.i], pp.i, pp.j, P.t, s);
    inter += s.inter;
    clamped += s.clamped;
  }
  inter_out += inter;
  clamped_out += clamped;
}

// The energy path: the outer lists (no pruning, so an energy evaluation never changes what later steps read),
// law_force and law_energy of any exponents.
void CpuBackend::pair_loop_energy(int tid, double* acc, long long& inter_out, double& energy_out) const {
  long long inter = 0;
  double energy = 0;
  for (int k = pair_split_[tid]; k < pair_split_[tid + 1]; ++k) {
    const PlatePair& pp = pairs_[k];
    if (pp.n_outer == 0) continue;
    PairSums s;
    pair_general<true>(pp.n_outer, ent_a_.data() + pp.start, ent_b_.data() + pp.start,
                       tmpl4_.data() + offset_base_[pp.i], tmpl4_.data() + offset_base_[pp.j], pose_[k], law_, s,
                       energy);
    add_pair(acc, rot_[pp.i], pp.i, pp.j, pose_[k].t, s);
    inter += s.inter;
  }
  inter_out += inter;
  energy_out += energy;
}

template <bool Energy>
void CpuBackend::wall_loop(int tid, double* A, double* WA, long long& pairs_out, long long& clamped_out,
                           double& energy_out) const {
  const PlateletTemplate& t = setup_.tmpl;
  const LawShape shape = law_.shape;
  const double cut = shape.cutoff;
  const long long n = static_cast<long long>(wall_items_.size());
  const long long i0 = n * tid / threads_, i1 = n * (tid + 1) / threads_;
  long long pairs = 0, clamped = 0;
  double energy = 0;
  for (long long i = i0; i < i1; ++i) {
    const WallItem it = wall_items_[i];
    const Wall& wl = walls_[it.wall];
    const Vec3 o = rot_[it.plate] * t.offset[offset_base_[it.plate] + it.sphere];
    Vec3 dir;
    const double r = wall_separation(static_cast<int>(wl.type), wl.point, wl.normal, wl.radius, pos_[it.plate] + o,
                                     t.radius[it.sphere], dir);
    if (r >= cut) continue;
    const LawCoeffs& c = law_.wall_coeffs(t.kind[it.sphere]);
    const double f = law_force(c, shape, r);
    if (Energy) energy += law_energy(c, shape, r);
    ++pairs;
    clamped += r < shape.r_min;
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
  clamped_out += clamped;
  energy_out += energy;
}

void CpuBackend::evaluate(bool want_energy, double* energy_out) {
  double t0 = omp_get_wtime();
  const bool poses_finite = update_poses(false);
  double t1 = omp_get_wtime();
  times_.positions += t1 - t0;
  const bool rb = needs_rebuild();
  double t2 = omp_get_wtime();
  times_.check += t2 - t1;
  if (rb) {
    rebuild();  // leaves the poses of the new pairs
    const double t = omp_get_wtime();
    times_.rebuild += t - t2;
    t2 = t;
  }

  const int nP = static_cast<int>(pos_.size());
  const int nW = static_cast<int>(walls_.size());
  const int nWs = std::max(nW, 1);
  const LawForm law = law_form_used();
  long long inter = 0, wpairs = 0, clamped = 0;
  double energy = 0, t_pairs_end = t2;
  // Below kParallelEntries list entries and wall items (dilute states) a fork/join costs more than the loops:
  // one thread then takes every share, with the same result.
  const bool parallel = static_cast<long long>(ent_a_.size() + wall_items_.size()) >= kParallelEntries;
#pragma omp parallel num_threads(threads_) reduction(+ : inter, wpairs, clamped, energy) if (parallel)
  {
    // Work is cut into threads_ shares; should the runtime give fewer threads, each takes several shares.
    const int nth = omp_get_num_threads();
    for (int tid = omp_get_thread_num(); tid < threads_; tid += nth) {
      double* A = acc_.data() + static_cast<size_t>(tid) * nP * kAcc;
      std::fill(A, A + static_cast<size_t>(nP) * kAcc, 0.0);
      std::fill(wall_acc_.data() + static_cast<size_t>(tid) * nWs * 4,
                wall_acc_.data() + static_cast<size_t>(tid + 1) * nWs * 4, 0.0);
      if (want_energy) pair_loop_energy(tid, A, inter, energy);
      else if (law == LawForm::General) pair_loop<kGeneral>(tid, A, inter, clamped);
      else if (law == LawForm::Fixed65) pair_loop<kFixed65>(tid, A, inter, clamped);
      else pair_loop<kFixed65Logistic>(tid, A, inter, clamped);
    }
    if (!wall_items_.empty()) {
#pragma omp barrier
#pragma omp master
      t_pairs_end = omp_get_wtime();
      for (int tid = omp_get_thread_num(); tid < threads_; tid += nth) {
        double* A = acc_.data() + static_cast<size_t>(tid) * nP * kAcc;
        double* WA = wall_acc_.data() + static_cast<size_t>(tid) * nWs * 4;
        if (want_energy) wall_loop<true>(tid, A, WA, wpairs, clamped, energy);
        else wall_loop<false>(tid, A, WA, wpairs, clamped, energy);
      }
    }
  }
  const double t3 = omp_get_wtime();
  if (wall_items_.empty()) t_pairs_end = t3;
  times_.pairs += t_pairs_end - t2;
  times_.walls += t3 - t_pairs_end;

  // Sum the per-thread accumulators in thread order: deterministic for a fixed thread count.
  bool bad = false;
#pragma omp parallel for num_threads(threads_) schedule(static) reduction(|| : bad) if (nP >= kParallelPlatelets)
  for (int p = 0; p < nP; ++p) {
    double v[kAcc] = {0, 0, 0, 0, 0, 0, 0};
    for (int th = 0; th < threads_; ++th) {
      const double* A = acc_.data() + (static_cast<size_t>(th) * nP + p) * kAcc;
      for (int k = 0; k < kAcc; ++k) v[k] += A[k];
    }
    force_[p] = {v[0], v[1], v[2]};
    torque_[p] = {v[3], v[4], v[5]};
    contact_sum_[p] = v[6];
    bad = bad || !(std::isfinite(v[0]) && std::isfinite(v[1]) && std::isfinite(v[2]) && std::isfinite(v[3]) &&
                   std::isfinite(v[4]) && std::isfinite(v[5]));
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
  if (!want_energy) {
    guard_clamped_ += clamped;
    guard_nonfinite_ = guard_nonfinite_ || bad || !poses_finite;
  }
  if (energy_out) *energy_out = energy;
  forces_valid_ = true;
}

}  // namespace claydem::cpu
