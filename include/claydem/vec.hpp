// Small POD vector / quaternion / 3x3 matrix math usable on host and device.
#pragma once
#include <cmath>

#include "claydem/hd.hpp"

namespace claydem {

struct Vec3 {
  double x, y, z;
};

CLAYDEM_HD Vec3 make_vec3(double x, double y, double z) { return Vec3{x, y, z}; }
CLAYDEM_HD Vec3 operator+(Vec3 a, Vec3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
CLAYDEM_HD Vec3 operator-(Vec3 a, Vec3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
CLAYDEM_HD Vec3 operator-(Vec3 a) { return {-a.x, -a.y, -a.z}; }
CLAYDEM_HD Vec3 operator*(double s, Vec3 a) { return {s * a.x, s * a.y, s * a.z}; }
CLAYDEM_HD Vec3 operator*(Vec3 a, double s) { return {s * a.x, s * a.y, s * a.z}; }
CLAYDEM_HD Vec3& operator+=(Vec3& a, Vec3 b) {
  a.x += b.x; a.y += b.y; a.z += b.z;
  return a;
}
CLAYDEM_HD Vec3& operator-=(Vec3& a, Vec3 b) {
  a.x -= b.x; a.y -= b.y; a.z -= b.z;
  return a;
}
CLAYDEM_HD double dot(Vec3 a, Vec3 b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
CLAYDEM_HD Vec3 cross(Vec3 a, Vec3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
CLAYDEM_HD double norm(Vec3 a) { return sqrt(dot(a, a)); }

// Unit quaternion (w, x, y, z) mapping body frame to world frame.
struct Quat {
  double w, x, y, z;
};

CLAYDEM_HD Quat operator*(Quat a, Quat b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z,
          a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
          a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}
CLAYDEM_HD Quat conj(Quat q) { return {q.w, -q.x, -q.y, -q.z}; }
CLAYDEM_HD Quat normalized(Quat q) {
  const double n = sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
  return {q.w / n, q.x / n, q.y / n, q.z / n};
}
CLAYDEM_HD Quat quat_from_axis_angle(Vec3 unit_axis, double angle) {
  const double s = sin(0.5 * angle);
  return {cos(0.5 * angle), s * unit_axis.x, s * unit_axis.y, s * unit_axis.z};
}

// Row-major rotation matrix.
struct Mat3 {
  double m[9];
};

CLAYDEM_HD Mat3 rotation_matrix(Quat q) {
  const double w = q.w, x = q.x, y = q.y, z = q.z;
  return Mat3{{1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
               2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
               2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)}};
}
CLAYDEM_HD Vec3 operator*(const Mat3& r, Vec3 v) {
  return {r.m[0] * v.x + r.m[1] * v.y + r.m[2] * v.z, r.m[3] * v.x + r.m[4] * v.y + r.m[5] * v.z,
          r.m[6] * v.x + r.m[7] * v.y + r.m[8] * v.z};
}
// R^T v: world to body.
CLAYDEM_HD Vec3 transpose_mul(const Mat3& r, Vec3 v) {
  return {r.m[0] * v.x + r.m[3] * v.y + r.m[6] * v.z, r.m[1] * v.x + r.m[4] * v.y + r.m[7] * v.z,
          r.m[2] * v.x + r.m[5] * v.y + r.m[8] * v.z};
}
CLAYDEM_HD Vec3 rotate(Quat q, Vec3 v) { return rotation_matrix(q) * v; }
// The body's normal (body z axis) in the world frame.
CLAYDEM_HD Vec3 body_normal(Quat q) {
  return {2 * (q.x * q.z + q.w * q.y), 2 * (q.y * q.z - q.w * q.x), 1 - 2 * (q.x * q.x + q.y * q.y)};
}

}  // namespace claydem
