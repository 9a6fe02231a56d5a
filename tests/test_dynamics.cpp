// Rigid-body dynamics through the CPU backend: energy of a collision without damping (bound, second order),
// free rotation of an asymmetric body against an independent RK4 integration, the torque-free symmetric top,
// and conservation of linear and angular momentum of a free interacting cluster. Run for every backend and mode
// (tests/backend_params.hpp).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <iostream>

#include "case.hpp"
#include "backend_params.hpp"
#include "test_helpers.hpp"
#include "timestep.hpp"

using namespace claydem;
using namespace claydem::test;

namespace {

struct EnergyTrace {
  double e0 = 0, max_dev = 0, final_dev = 0, peak_ke = 0, final_pe = 0, min_pe = 0, max_pe = 0;
  long long peak_pairs = 0;
};

// Runs two platelets for `duration` us at step dt and records total energy (kinetic from the report plus the
// backend's potential energy) after every step.
EnergyTrace run_collision(const BackendTest& bt, const PlateletState& s, double dt, double duration) {
  const PlateletTemplate& t = default_template();
  auto b = bt.make();
  b->initialize(make_setup(t, test_law(), Box{}, {}, 1), s);
  Dynamics dyn;  // no gravity, no damping
  dyn.dt = dt;
  EnergyTrace tr;
  tr.e0 = b->report().kinetic_energy + b->potential_energy();
  const long long steps = std::llround(duration / dt);
  for (long long i = 0; i < steps; ++i) {
    b->advance(1, dyn);
    const StepReport r = b->report();
    const double pe = b->potential_energy();
    const double e = r.kinetic_energy + pe;
    tr.max_dev = std::max(tr.max_dev, std::fabs(e - tr.e0));
    tr.peak_ke = std::max(tr.peak_ke, r.kinetic_energy);
    tr.min_pe = std::min(tr.min_pe, pe);
    tr.max_pe = std::max(tr.max_pe, pe);
    tr.peak_pairs = std::max(tr.peak_pairs, r.interacting_pairs);
    tr.final_dev = e - tr.e0;
    tr.final_pe = pe;
  }
  return tr;
}

double automatic_dt() {
  Case c;  // time.factor 0.2, time.contacts 6: the defaults every case gets
  return estimate_time_step(c, default_template(), test_law()).dt;
}

// Two platelets 0.003 um outside each other's cutoff, closing at 0.4 um/us.
PlateletState face_to_face_collision() {
  const PlateletTemplate& t = default_template();
  PlateletState s;
  const Quat qb = quat_from_axis_angle({0, 0, 1}, 0.41);
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add(place_at_separation(t, {0, 0, 0}, {1, 0, 0, 0}, qb, {0.05, -0.02, 1.0}, 0.013), qb);
  s.vel[0] = {0, 0, 0.2};
  s.vel[1] = {0, 0, -0.2};
  return s;
}

// A platelet tilted by 0.35 rad, slightly spinning, hitting the other's face with its lower edge, off centre:
// EF and then FF pairs, torques and rotation.
PlateletState oblique_collision() {
  const PlateletTemplate& t = default_template();
  PlateletState s;
  const Quat qb = normalized(quat_from_axis_angle({1, 0, 0}, 0.35) * quat_from_axis_angle({0, 0, 1}, 0.2));
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add(place_at_separation(t, {0, 0, 0}, {1, 0, 0, 0}, qb, {0.05, 0.25, 1.0}, 0.013), qb);
  s.vel[1] = {0.02, 0, -0.3};
  const Vec3 w_world{0.8, 0.3, 0.5};
  const Vec3 wb = transpose_mul(rotation_matrix(qb), w_world);
  s.angmom[1] = {t.inertia.x * wb.x, t.inertia.y * wb.y, t.inertia.z * wb.z};
  return s;
}

}  // namespace

class RigidDynamics : public BackendTest {};

// Bound: with the automatic step, the total energy of an undamped collision deviates from its initial value by
// less than 4e-3 of the peak kinetic energy at any time during the collision. That is the bounded fluctuation of
// velocity Verlet, ~(w dt)^2/8 of the contact's energy, and the automatic step gives w dt ~ 0.16 for a single FF
// contact (factor 0.2, Z = 6), i.e. ~3e-3. It is not drift: once the platelets have separated the energy is back
// to within 1e-4 of its start (measured ~1e-6). What remains then is the hard cutoff: the energy (integral of F
// from r to the cutoff) is continuous there, but the force steps by F(cutoff) (~1% of the FF well's deepest
// force with this law), which costs an O(F(cutoff) v dt) error, of random sign, per sphere pair crossing the
// cutoff. Halving dt divides the in-collision deviation by ~4 (second order).
void check_energy(const BackendTest& bt, const PlateletState& s, double duration, const char* what) {
  const double dt = automatic_dt();
  ASSERT_GT(dt, 1e-6);
  ASSERT_LT(dt, 1e-2);
  const EnergyTrace a = run_collision(bt, s, dt, duration);
  const EnergyTrace h = run_collision(bt, s, 0.5 * dt, duration);
  std::cout << what << ": dt " << dt << " us, peak KE " << a.peak_ke << " fJ, PE range [" << a.min_pe << ", "
            << a.max_pe << "] fJ, peak pairs " << a.peak_pairs << ", max |dE|/KEpeak " << a.max_dev / a.peak_ke
            << " (dt/2: " << h.max_dev / a.peak_ke << ", ratio " << a.max_dev / h.max_dev << "), final dE/KEpeak "
            << a.final_dev / a.peak_ke << " (dt/2: " << h.final_dev / a.peak_ke << "), final PE " << a.final_pe
            << "\n";
  // It is a real collision: many sphere pairs, a sizeable share of the energy in the potential at some time,
  // and over by the end.
  EXPECT_GT(a.peak_pairs, 15) << what;
  EXPECT_GT(std::max(-a.min_pe, a.max_pe), 0.05 * a.peak_ke) << what;
  EXPECT_EQ(a.final_pe, 0.0) << what << ": the platelets separated again";
  EXPECT_LT(a.max_dev, 4e-3 * a.peak_ke) << what;
  EXPECT_LT(std::fabs(a.final_dev), 1e-4 * a.peak_ke) << what;
  const double ratio = a.max_dev / h.max_dev;
  EXPECT_GT(ratio, 3.0) << what << ": second order";
  EXPECT_LT(ratio, 5.0) << what << ": second order";
}

TEST_P(RigidDynamics, EnergyConservedInFaceToFaceCollision) { check_energy(*this, face_to_face_collision(), 0.12, "FF collision"); }

TEST_P(RigidDynamics, EnergyConservedInObliqueCollision) { check_energy(*this, oblique_collision(), 0.08, "oblique collision"); }

// Body-frame Euler equations dL/dt = L x omega with omega = I^-1 L, and q' = q (0, omega)/2, by RK4.
struct Rotor {
  Quat q;
  Vec3 L;
};
Rotor rotor_rate(const Rotor& r, Vec3 I) {
  const Vec3 w{r.L.x / I.x, r.L.y / I.y, r.L.z / I.z};
  const Quat dq = r.q * Quat{0, w.x, w.y, w.z};
  return {{0.5 * dq.w, 0.5 * dq.x, 0.5 * dq.y, 0.5 * dq.z}, cross(r.L, w)};
}
Rotor axpy(const Rotor& r, double h, const Rotor& k) {
  return {{r.q.w + h * k.q.w, r.q.x + h * k.q.x, r.q.y + h * k.q.y, r.q.z + h * k.q.z}, r.L + h * k.L};
}
Rotor rk4(Rotor r, Vec3 I, double h, long long n) {
  for (long long i = 0; i < n; ++i) {
    const Rotor k1 = rotor_rate(r, I), k2 = rotor_rate(axpy(r, 0.5 * h, k1), I);
    const Rotor k3 = rotor_rate(axpy(r, 0.5 * h, k2), I), k4 = rotor_rate(axpy(r, h, k3), I);
    r.q = {r.q.w + h / 6 * (k1.q.w + 2 * k2.q.w + 2 * k3.q.w + k4.q.w),
           r.q.x + h / 6 * (k1.q.x + 2 * k2.q.x + 2 * k3.q.x + k4.q.x),
           r.q.y + h / 6 * (k1.q.y + 2 * k2.q.y + 2 * k3.q.y + k4.q.y),
           r.q.z + h / 6 * (k1.q.z + 2 * k2.q.z + 2 * k3.q.z + k4.q.z)};
    r.L = r.L + (h / 6) * (k1.L + 2.0 * k2.L + 2.0 * k3.L + k4.L);
    r.q = normalized(r.q);
  }
  return r;
}
double rotation_distance(Quat a, Quat b) {
  const Mat3 A = rotation_matrix(a), B = rotation_matrix(b);
  double d = 0;
  for (int i = 0; i < 9; ++i) d = std::max(d, std::fabs(A.m[i] - B.m[i]));
  return d;
}

struct FreeBodyRun {
  Quat q;
  Vec3 L_body;
  double max_world_L_dev = 0;
};

// A single platelet in free space with the given principal moments, advanced by the backend.
FreeBodyRun run_free_body(const BackendTest& bt, Vec3 inertia, Quat q0, Vec3 omega_body, double dt, long long steps, int samples) {
  PlateletTemplate t = default_template();
  t.inertia = inertia;
  PlateletState s;
  s.add({0.1, 0.2, 0.3}, q0);
  s.angmom[0] = {inertia.x * omega_body.x, inertia.y * omega_body.y, inertia.z * omega_body.z};
  const Vec3 Lw0 = world_spin(q0, s.angmom[0]);
  auto b = bt.make();
  b->initialize(make_setup(t, test_law(), Box{}, {}, 1), s);
  Dynamics dyn;
  dyn.dt = dt;
  FreeBodyRun out;
  const long long chunk = steps / samples;
  for (int k = 0; k < samples; ++k) {
    b->advance(static_cast<int>(chunk), dyn);
    PlateletState o;
    b->download(o);
    out.max_world_L_dev = std::max(out.max_world_L_dev, norm(world_spin(o.quat[0], o.angmom[0]) - Lw0) / norm(Lw0));
    out.q = o.quat[0];
    out.L_body = o.angmom[0];
  }
  return out;
}

TEST_P(RigidDynamics, FreeAsymmetricBodyMatchesEulerEquations) {
  // Principal moments 1 : 2 : 3 (pg um^2), spinning mostly about the major axis, with sizeable components on the
  // other two so that the body nutates strongly; 4000 steps of 0.005 us = 20 us, about 6 turns.
  const Vec3 I{1e-3, 2e-3, 3e-3};
  const Quat q0 = normalized(Quat{0.9, 0.1, -0.3, 0.2});
  const Vec3 w0{0.6, 0.5, 2.0};
  const double dt = 0.005, T = 20.0;
  const long long n = std::llround(T / dt);
  const FreeBodyRun a = run_free_body(*this, I, q0, w0, dt, n, 20);
  const FreeBodyRun h = run_free_body(*this, I, q0, w0, 0.5 * dt, 2 * n, 20);
  const Rotor ref = rk4({q0, {I.x * w0.x, I.y * w0.y, I.z * w0.z}}, I, dt / 50, 50 * n);
  // Independent check of the reference itself: it conserves |L| and the rotational energy to high accuracy.
  const Vec3 L0{I.x * w0.x, I.y * w0.y, I.z * w0.z};
  EXPECT_NEAR(norm(ref.L) / norm(L0), 1.0, 1e-11);
  const double err = rotation_distance(a.q, ref.q), err_h = rotation_distance(h.q, ref.q);
  const double lerr = norm(a.L_body - ref.L) / norm(L0), lerr_h = norm(h.L_body - ref.L) / norm(L0);
  std::cout << "free asymmetric body: world |dL|/|L| " << a.max_world_L_dev << ", rotation error " << err
            << " (dt/2: " << err_h << "), body L error " << lerr << " (dt/2: " << lerr_h << ")\n";
  // World angular momentum: conserved by construction (every sub-step is an exact rotation), to round-off.
  EXPECT_LT(a.max_world_L_dev, 1e-12);
  EXPECT_LT(h.max_world_L_dev, 1e-12);
  // The orientation follows the exact solution, to second order in dt.
  EXPECT_LT(err, 2e-3);
  EXPECT_LT(lerr, 2e-3);
  EXPECT_GT(err / err_h, 3.0);
  EXPECT_LT(err / err_h, 5.0);
  EXPECT_GT(lerr / lerr_h, 3.0);
  EXPECT_LT(lerr / lerr_h, 5.0);
  // The body really moved: the body-frame angular momentum turned far from its start.
  EXPECT_GT(norm(ref.L - L0) / norm(L0), 0.1);
}

// Torque-free symmetric top (I1 = I2): in the body frame the angular velocity's transverse part turns about the
// symmetry axis at Omega = (I3 - I1)/I1 w3, and in the world frame the symmetry axis precesses about L at |L|/I1.
TEST_P(RigidDynamics, SymmetricTopPrecessesAtTheAnalyticRates) {
  const double I1 = 1e-3, I3 = 2.2e-3, w3 = 1.0, wt = 0.3;
  const Vec3 I{I1, I1, I3};
  const Quat q0{1, 0, 0, 0};
  const double dt = 0.002, T = 10.0;
  const long long n = std::llround(T / dt);
  const FreeBodyRun a = run_free_body(*this, I, q0, {wt, 0, w3}, dt, n, 10);
  const double Omega = (I3 - I1) / I1 * w3;
  // Body frame: L_body = (I1 wt cos(Omega T), I1 wt sin(Omega T), I3 w3).
  const double ang = std::atan2(a.L_body.y, a.L_body.x);
  const double want = std::remainder(Omega * T, 2 * M_PI);
  const double body_err = std::fabs(std::remainder(ang - want, 2 * M_PI));
  EXPECT_LT(body_err, 1e-4) << "body-frame precession angle " << ang << " vs " << want;
  EXPECT_NEAR(a.L_body.z / I3, w3, 1e-5);
  EXPECT_NEAR(std::hypot(a.L_body.x, a.L_body.y) / I1, wt, 1e-5);
  // World frame: e3 = R z precesses about the fixed L_world at rate |L|/I1.
  const Vec3 Lw{I1 * wt, 0, I3 * w3};
  const double Lm = norm(Lw);
  const Vec3 k = (1.0 / Lm) * Lw;
  const Vec3 ex = [&] {  // a basis of the plane normal to L
    const Vec3 v = Vec3{1, 0, 0} - k.x * k;
    return (1.0 / norm(v)) * v;
  }();
  const Vec3 ey = cross(k, ex);
  auto phase = [&](Vec3 e3) { return std::atan2(dot(e3, ey), dot(e3, ex)); };
  const double phi0 = phase(rotate(q0, {0, 0, 1})), phi = phase(rotate(a.q, {0, 0, 1}));
  const double world_err = std::fabs(std::remainder(phi - phi0 - Lm / I1 * T, 2 * M_PI));
  std::cout << "symmetric top: body precession error " << body_err << " rad, world precession error " << world_err
            << " rad after " << Omega * T << " and " << Lm / I1 * T << " rad\n";
  EXPECT_LT(world_err, 1e-4);
  // The nutation angle (between e3 and L) is constant.
  EXPECT_NEAR(dot(rotate(a.q, {0, 0, 1}), k), I3 * w3 / Lm, 1e-6);
  EXPECT_LT(a.max_world_L_dev, 1e-12);
}

// Linear momentum and total angular momentum about the centre of mass (orbital + spin) of a free cluster of
// interacting platelets, over many steps with contacts forming and breaking.
TEST_P(RigidDynamics, FreeClusterConservesMomentum) {
  const PlateletTemplate& t = default_template();
  DenseOptions o;
  o.columns_x = o.columns_y = 1;
  o.stack_height = 3;
  o.free_platelets = 4;
  o.seed = 31;
  PlateletState s = dense_configuration(t, o);
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g(0.0, 1.0);
  for (int p = 0; p < s.count(); ++p) {
    s.vel[p] = {0.05 * g(rng), 0.05 * g(rng), 0.05 * g(rng)};
    const Vec3 wb{0.5 * g(rng), 0.5 * g(rng), 0.5 * g(rng)};
    s.angmom[p] = {t.inertia.x * wb.x, t.inertia.y * wb.y, t.inertia.z * wb.z};
  }
  auto momenta = [&](const PlateletState& st, Vec3& P, Vec3& L, double& Pscale, double& Lscale) {
    P = {0, 0, 0};
    Vec3 X{0, 0, 0};
    for (int p = 0; p < st.count(); ++p) X += st.pos[p];
    X = (1.0 / st.count()) * X;
    L = {0, 0, 0};
    Pscale = Lscale = 0;
    for (int p = 0; p < st.count(); ++p) {
      P += t.mass * st.vel[p];
      const Vec3 orb = cross(st.pos[p] - X, t.mass * st.vel[p]), spin = world_spin(st.quat[p], st.angmom[p]);
      L += orb + spin;
      Pscale += t.mass * norm(st.vel[p]);
      Lscale += norm(orb) + norm(spin);
    }
  };
  auto b = make();
  b->initialize(make_setup(t, test_law(), Box{}, {}, 1), s);
  Dynamics dyn;
  dyn.dt = automatic_dt();
  PlateletState s0, s1;
  b->download(s0);
  Vec3 P0, L0, P1, L1;
  double ps, ls, ps1, ls1;
  momenta(s0, P0, L0, ps, ls);
  ASSERT_GT(b->report().interacting_pairs, 100);
  b->advance(400, dyn);
  b->download(s1);
  momenta(s1, P1, L1, ps1, ls1);
  double dv = 0;
  for (int p = 0; p < s.count(); ++p) dv = std::max(dv, norm(s1.vel[p] - s0.vel[p]));
  std::cout << "free cluster: " << s.count() << " platelets, 400 steps, |dP|/sum|p| " << norm(P1 - P0) / ps
            << ", |dL|/sum|l| " << norm(L1 - L0) / ls << ", largest velocity change " << dv << " um/us\n";
  // The interactions redistribute momentum between platelets (the test is not trivially satisfied)...
  EXPECT_GT(dv, 1e-3);
  // ...but the totals stay put.
  EXPECT_LT(norm(P1 - P0), tol(1e-12, ps));
  EXPECT_LT(norm(L1 - L0), tol(1e-12, ls));
}

// Gravity, damping and velocity scaling on a free platelet, against closed forms of the kick-drift-kick scheme.
namespace {
struct FreeRun {
  PlateletState s;
  StepReport r;
};
FreeRun run_single(const BackendTest& bt, const PlateletState& s0, const Dynamics& dyn, int steps, double scale = 1.0) {
  auto b = bt.make();
  b->initialize(make_setup(default_template(), test_law(), Box{}, {}, 1), s0);
  b->advance(steps, dyn);
  if (scale != 1.0) b->scale_velocities(scale);
  FreeRun out;
  b->download(out.s);
  out.r = b->report();
  return out;
}
PlateletState moving_platelet() {
  const PlateletTemplate& t = default_template();
  PlateletState s;
  s.add({0.1, -0.2, 5.0}, normalized(Quat{0.9, 0.2, -0.1, 0.3}));
  s.vel[0] = {0.3, -0.1, 0.2};
  s.angmom[0] = {t.inertia.x * 0.7, t.inertia.y * -0.4, t.inertia.z * 1.1};
  return s;
}
}  // namespace

TEST_P(RigidDynamics, GravityFreeFallIsExactForConstantForce) {
  // Velocity Verlet integrates a constant force exactly: v = v0 + g t, x = x0 + v0 t + g t^2 / 2.
  const PlateletState s0 = moving_platelet();
  Dynamics dyn;
  dyn.dt = 0.01;
  dyn.gravity = {0, 0, -1e-5 * 1e4};
  const int n = 500;
  const FreeRun f = run_single(*this, s0, dyn, n);
  const double T = n * dyn.dt;
  EXPECT_NEAR(f.s.vel[0].z, s0.vel[0].z + dyn.gravity.z * T, 1e-13);
  EXPECT_NEAR(f.s.pos[0].z, s0.pos[0].z + s0.vel[0].z * T + 0.5 * dyn.gravity.z * T * T, 1e-12);
  EXPECT_NEAR(f.s.pos[0].x, s0.pos[0].x + s0.vel[0].x * T, 1e-12);
  EXPECT_EQ(f.s.vel[0].x, s0.vel[0].x);
  // The net force on a free falling platelet is its weight: the unbalanced ratio is that of free motion.
  EXPECT_EQ(f.r.interacting_pairs, 0);
  EXPECT_NEAR(f.r.sum_net_force, default_template().mass * 0.1, 1e-15);
}

TEST_P(RigidDynamics, ViscousDampingDecaysAtItsRate) {
  // With only viscous damping each half kick multiplies v (and the body L, whose length the free rotation keeps)
  // by (1 - c dt/2): after n steps the factor is (1 - c dt/2)^(2n) ~ exp(-c t).
  const PlateletState s0 = moving_platelet();
  Dynamics dyn;
  dyn.dt = 0.01;
  dyn.damping.viscous = 0.5;  // 1/us
  const int n = 300;
  const FreeRun f = run_single(*this, s0, dyn, n);
  const double factor = std::pow(1 - 0.5 * dyn.damping.viscous * dyn.dt, 2 * n);
  EXPECT_NEAR(norm(f.s.vel[0]) / norm(s0.vel[0]), factor, 1e-12);
  EXPECT_NEAR(norm(f.s.angmom[0]) / norm(s0.angmom[0]), factor, 1e-12);
  EXPECT_NEAR(factor, std::exp(-dyn.damping.viscous * n * dyn.dt), 2e-3);
}

TEST_P(RigidDynamics, LocalDampingReducesTheDrivingForceAgainstTheMotion) {
  // Cundall local damping with coefficient a: a platelet falling from rest feels (1 - a) of its weight once it
  // moves (the very first half kick, at v = 0, is undamped): v_z(n) = g dt (n - a (n - 1/2)).
  PlateletState s0 = moving_platelet();
  s0.vel[0] = {0, 0, 0};
  s0.angmom[0] = {0, 0, 0};
  Dynamics dyn;
  dyn.dt = 0.01;
  dyn.gravity = {0, 0, -0.1};
  dyn.damping.local = 0.3;
  const int n = 200;
  const FreeRun f = run_single(*this, s0, dyn, n);
  EXPECT_NEAR(f.s.vel[0].z, dyn.gravity.z * dyn.dt * (n - 0.3 * (n - 0.5)), 1e-12);
  EXPECT_EQ(f.s.vel[0].x, 0.0);
  // Without motion there is nothing to damp: a platelet at rest under no force stays at rest.
  Dynamics none;
  none.dt = 0.01;
  none.damping.local = 0.3;
  const FreeRun g = run_single(*this, s0, none, 10);
  EXPECT_EQ(norm(g.s.vel[0]), 0.0);
}

TEST_P(RigidDynamics, ScaleVelocitiesScalesTranslationAndRotation) {
  const PlateletState s0 = moving_platelet();
  Dynamics dyn;
  dyn.dt = 0.01;
  const FreeRun a = run_single(*this, s0, dyn, 3), b = run_single(*this, s0, dyn, 3, 0.99);
  EXPECT_NEAR(norm(b.s.vel[0]) / norm(a.s.vel[0]), 0.99, 1e-15);
  EXPECT_NEAR(norm(b.s.angmom[0]) / norm(a.s.angmom[0]), 0.99, 1e-15);
  EXPECT_NEAR(b.r.kinetic_energy / a.r.kinetic_energy, 0.99 * 0.99, 1e-14);
}

CLAYDEM_BACKEND_TESTS(RigidDynamics);
