// Platelet-pair evaluation that exploits rigidity, written once for every backend.
//
// Two platelets i, j interact only through template sphere pairs (a of i, b of j). In the body frame of i the
// spheres of i never move, and sphere b of j sits at R o_b + t with the relative pose
//     R = R_i^T R_j,   t = R_i^T (x_j + shift - x_i)        (shift: the periodic image of j)
// so a pair list of template index pairs (a, b), built once with a skin, stays valid while the relative pose
// moves every sphere of j by less than the skin (relative_motion_bound < skin): no per-sphere world position
// is ever formed, stored or gathered; collective motion of a stack costs no rebuild; and only one side moves,
// so the full skin is available instead of half of it. Pairs of platelets that are not yet in the list can
// only appear once some platelet centre has moved half the skin (bounding spheres, rotation-free).
//
// Forces are summed in i's frame: F_i = sum g_ab, tau_i = sum o_a x g_ab (about x_i); the torque on j about
// x_j is -(tau_i - t x F_i) exactly, because each g_ab is parallel to the separation vector d_ab (central
// force): sum ((o_a - d_ab) - t) x (-g_ab) = -tau_i + t x F_i. Both are turned to world frame by R_i.
#pragma once
#include <cmath>

#include "claydem/force_law.hpp"
#include "claydem/hd.hpp"
#include "claydem/rigid_body.hpp"
#include "claydem/vec.hpp"

namespace claydem {

// Pose of platelet j in the body frame of platelet i.
struct RelPose {
  Mat3 R;  // R_i^T R_j
  Vec3 t;  // R_i^T (x_j + shift - x_i)
};

CLAYDEM_HD Mat3 transpose_mul(const Mat3& a, const Mat3& b) {  // a^T b
  Mat3 m;
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) m.m[3 * r + c] = a.m[r] * b.m[c] + a.m[3 + r] * b.m[3 + c] + a.m[6 + r] * b.m[6 + c];
  return m;
}

// dx = x_j + shift - x_i, already with the periodic image applied.
CLAYDEM_HD RelPose relative_pose(const Mat3& Ri, const Mat3& Rj, Vec3 dx) {
  return RelPose{transpose_mul(Ri, Rj), transpose_mul(Ri, dx)};
}

// Relative orientation conj(q_i) q_j (body of j to body of i) and the bound on how far any sphere of j within
// `radius` of x_j has moved in i's frame between a reference relative pose (q0, t0) and now (q1, t1).
CLAYDEM_HD Quat relative_quat(Quat qi, Quat qj) { return conj(qi) * qj; }
CLAYDEM_HD double relative_motion_bound(Quat q0, Vec3 t0, Quat q1, Vec3 t1, double radius) {
  return displacement_bound(t0, q0, t1, q1, radius);
}

// Separation vector from sphere b of j to sphere a of i, in i's frame, and j's lever arm (R o_b).
CLAYDEM_HD Vec3 pair_separation(const RelPose& P, Vec3 oa, Vec3 ob, Vec3& lever_b) {
  lever_b = P.R * ob;
  return oa - (lever_b + P.t);
}

// The force of the law on sphere a (i's frame) from the separation vector d (b to a), for the law form Law
// (LawForm): g = F(r) d / |d|. Returns false beyond the cutoff (g untouched). |F| goes to f_abs, and
// clamped is set when r < r_min (the clamp of force_law.hpp was used).
template <int Law>
CLAYDEM_HD bool sphere_pair_force(Vec3 d, double ra, double rb, const LawCoeffs& c, const LawShape& s, Vec3& g,
                                  double& f_abs, bool& clamped) {
  const double d2 = dot(d, d);
  const double lim = ra + rb + s.cutoff;
  if (d2 >= lim * lim) return false;
  double f, inv_d;
  if (Law == static_cast<int>(LawForm::General)) {
    const double dist = sqrt(d2);
    inv_d = 1.0 / dist;
    const double r = dist - ra - rb;
    clamped = r < s.r_min;
    f = law_force_t<LawForm::General>(c, s, r);
  } else {
#if defined(__CUDA_ARCH__) || defined(__HIP_DEVICE_COMPILE__)
    inv_d = rsqrt(d2);  // one instruction sequence for distance and direction (as the sphere path)
#else
    inv_d = 1.0 / sqrt(d2);
#endif
    const double r = d2 * inv_d - ra - rb;
    clamped = r < s.r_min;
    f = law_force_t<static_cast<LawForm>(Law)>(c, s, r);
  }
  const double k = f * inv_d;
  g = Vec3{k * d.x, k * d.y, k * d.z};
  f_abs = fabs(f);
  return true;
}

// Torque on j about x_j, in i's frame, from the sums over a platelet pair (see the header comment).
CLAYDEM_HD Vec3 partner_torque(Vec3 tau_i, Vec3 F_i, Vec3 t) { return cross(t, F_i) - tau_i; }

}  // namespace claydem
