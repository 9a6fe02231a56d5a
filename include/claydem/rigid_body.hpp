// Rigid-body integration of one platelet, written once for every backend.
//
// Scheme: velocity Verlet for translation; for rotation the symplectic, time-reversible splitting of
// Dullweber, Leimkuhler & McLachlan (1997): the free rotor is advanced by exact rotations about the body
// axes in the order x(h/2) y(h/2) z(h) y(h/2) x(h/2), with the angular momentum held in the body frame.
// Kick(h/2) - drift(h) - forces - kick(h/2). Damping acts in the kicks (so it breaks reversibility, as it
// should); without damping the scheme conserves energy to O(dt^2) with no drift and angular momentum of a
// free body exactly up to round-off.
#pragma once
#include "claydem/hd.hpp"
#include "claydem/vec.hpp"

namespace claydem {

struct DampingParams {
  double local = 0.0;    // Cundall local damping coefficient (paper: 0.02 while loading)
  double viscous = 0.0;  // 1/us: F -= viscous * m * v, T -= viscous * I * omega
};

CLAYDEM_HD double sign_of(double v) { return v > 0 ? 1.0 : (v < 0 ? -1.0 : 0.0); }

// Cundall local damping: each component of the unbalanced force is reduced by coeff*|F| against the
// direction of motion. It removes energy only where the body moves, and leaves a static balance unchanged.
CLAYDEM_HD Vec3 local_damping(Vec3 f, Vec3 v, double coeff) {
  return {f.x - coeff * fabs(f.x) * sign_of(v.x), f.y - coeff * fabs(f.y) * sign_of(v.y),
          f.z - coeff * fabs(f.z) * sign_of(v.z)};
}

CLAYDEM_HD Vec3 body_omega(Vec3 L_body, Vec3 inertia) {
  return {L_body.x / inertia.x, L_body.y / inertia.y, L_body.z / inertia.z};
}

// Half kick: v += h F/m, L_body += h R^T T, with damping applied to the total force and torque.
CLAYDEM_HD void kick(Vec3& vel, Vec3& L_body, Quat q, Vec3 force, Vec3 torque, double mass, Vec3 inertia,
                     Vec3 gravity, const DampingParams& damp, double h) {
  Vec3 f = force + mass * gravity;
  const Mat3 R = rotation_matrix(q);
  Vec3 t_body = transpose_mul(R, torque);
  const Vec3 w_body = body_omega(L_body, inertia);
  if (damp.local != 0.0) {
    f = local_damping(f, vel, damp.local);
    // In the body frame the inertia is diagonal, so the damping acts per principal axis.
    t_body = local_damping(t_body, w_body, damp.local);
  }
  if (damp.viscous != 0.0) {
    f -= (damp.viscous * mass) * vel;
    t_body -= damp.viscous * Vec3{inertia.x * w_body.x, inertia.y * w_body.y, inertia.z * w_body.z};
  }
  vel += (h / mass) * f;
  L_body += h * t_body;
}

// Exact free rotation about body axis `axis` (0,1,2) by the angle implied by L_body over time h.
CLAYDEM_HD void rotate_about_body_axis(Quat& q, Vec3& L, Vec3 inertia, int axis, double h) {
  double Li = axis == 0 ? L.x : (axis == 1 ? L.y : L.z);
  double Ii = axis == 0 ? inertia.x : (axis == 1 ? inertia.y : inertia.z);
  // One sine and cosine of the half angle (one sincos on the device); the full angle's from the
  // double-angle identities, which keep c^2 + s^2 = 1 to round-off. The five rotations of a drift are one
  // dependent chain: on a GPU that chain is a one-thread-per-platelet kernel's latency (4 calls -> 1 sincos each).
  const double half = 0.5 * h * Li / Ii;
  double sh, ch;
#if defined(__CUDA_ARCH__) || defined(__HIP_DEVICE_COMPILE__)
  sincos(half, &sh, &ch);  // nvcc does not fuse a sin and a cos (PTX: two argument reductions)
#else
  sh = sin(half);
  ch = cos(half);
#endif
  const double c = 1.0 - 2.0 * sh * sh, s = 2.0 * sh * ch;
  // The body turns by the full angle about its axis; the body-frame angular momentum turns back by it.
  if (axis == 0) {
    q = q * Quat{ch, sh, 0, 0};
    const double y = c * L.y + s * L.z, z = -s * L.y + c * L.z;
    L.y = y; L.z = z;
  } else if (axis == 1) {
    q = q * Quat{ch, 0, sh, 0};
    const double z = c * L.z + s * L.x, x = -s * L.z + c * L.x;
    L.z = z; L.x = x;
  } else {
    q = q * Quat{ch, 0, 0, sh};
    const double x = c * L.x + s * L.y, y = -s * L.x + c * L.y;
    L.x = x; L.y = y;
  }
}

CLAYDEM_HD void drift(Vec3& pos, Quat& q, Vec3& L_body, Vec3 vel, Vec3 inertia, double h) {
  pos += h * vel;
  rotate_about_body_axis(q, L_body, inertia, 0, 0.5 * h);
  rotate_about_body_axis(q, L_body, inertia, 1, 0.5 * h);
  rotate_about_body_axis(q, L_body, inertia, 2, h);
  rotate_about_body_axis(q, L_body, inertia, 1, 0.5 * h);
  rotate_about_body_axis(q, L_body, inertia, 0, 0.5 * h);
  q = normalized(q);
}

CLAYDEM_HD double kinetic_energy(Vec3 vel, Vec3 L_body, double mass, Vec3 inertia) {
  return 0.5 * mass * dot(vel, vel) +
         0.5 * (L_body.x * L_body.x / inertia.x + L_body.y * L_body.y / inertia.y +
                L_body.z * L_body.z / inertia.z);
}

// Upper bound on how far any sphere at distance <= radius from the centre has moved between two poses.
CLAYDEM_HD double displacement_bound(Vec3 x0, Quat q0, Vec3 x1, Quat q1, double radius) {
  const Quat d = conj(q0) * q1;
  const double vnorm = sqrt(d.x * d.x + d.y * d.y + d.z * d.z);
  // |R v - v| <= 2 sin(angle/2) |v| and sin(angle/2) = |vector part| of the relative quaternion.
  return norm(x1 - x0) + 2.0 * vnorm * radius;
}

}  // namespace claydem
