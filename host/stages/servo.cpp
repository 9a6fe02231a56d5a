#include "stages/servo.hpp"

#include <algorithm>
#include <cmath>
#include <vector>

#include "timestep.hpp"

namespace claydem {

ServoLimits servo_limits(const ServoSettings& s, double s0, double k_ff, double mass) {
  ServoLimits l;
  l.contact_period = 2 * M_PI * std::sqrt(mass / std::max(k_ff, 1e-300));
  l.v_max_contact = s.speed_fraction * s0 / l.contact_period;
  return l;
}

double servo_speed_limit(const ServoSettings& s, const ServoLimits& l, double target, double height, double rho,
                         double diameter) {
  double v = l.v_max_contact;
  if (s.inertial_cap > 0 && height > 0 && rho > 0 && diameter > 0)
    v = std::min(v, s.inertial_cap * height * std::sqrt(target / rho) / diameter);
  return v;
}

double servo_effective_stiffness(double kc, double ks) {
  if (!(kc > 0)) return 0;
  if (ks < 0) return kc;
  return std::clamp(ks, 1e-3 * kc, kc);
}

double servo_speed(const ServoSettings& s, double v_max, double target, double sigma, double area, double k_wall,
                   double period, double filter_time) {
  const double err = target - sigma;
  double gain = s.band > 0 && target > 0 ? v_max / (s.band * target) : 1e300;
  if (k_wall > 0) {
    gain = std::min(gain, s.alpha * area / (k_wall * period));
    if (filter_time > 0) gain = std::min(gain, area / (4 * k_wall * filter_time));
  }
  return std::clamp(gain * err, -v_max, v_max);
}

double servo_filter_step(double filtered, double sigma, double period, double filter_time) {
  if (!(filter_time > 0) || std::isnan(filtered)) return sigma;
  return filtered + (1 - std::exp(-period / filter_time)) * (sigma - filtered);
}

// Summed per platelet, in parallel, and then over the platelets in their order: the same value whatever the
// number of threads. The CPU backend's servo runs it every servo period (20 steps); in series it took 0.35-0.38 ms
// for the 28-35 platelets touching the platen of reduced case D (2-core CPU). The CUDA backend forms the same sum on
// the device (Backend::wall_stiffness): on the host, with the download, it cost D's loading 0.08-0.13 ms a period
// on H100 machines, 12-17 % of its steps a second (bench/NOTES.md, session 22).
double wall_tangent_stiffness(const PlateletTemplate& t, const LawTable& law, const PlateletState& s,
                              const Wall& w, int* touching) {
  const double cut = law.shape.cutoff;
  const int n_plate = s.count();
  std::vector<double> k_of(n_plate, 0.0);
  std::vector<char> touches(n_plate, 0);
#pragma omp parallel for schedule(dynamic, 4) if (n_plate > 64)
  for (int p = 0; p < n_plate; ++p) {
    Vec3 dir;
    const double c = wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, s.pos[p], 0.0, dir);
    if (c > t.bounding_radius + cut) continue;
    const Mat3 R = rotation_matrix(s.quat[p]);
    double k = 0;
    bool any = false;
    const Vec3* off = t.offsets_of_platelet(s.id[p]);
    // A plane's separation is affine in the template offset: the body-frame normal gives each sphere's a
    // cheap lower bound, with a margin far above rounding, so only spheres near the wall take the exact form.
    const bool plane = w.type == WallType::Plane;
    const Vec3 nb = transpose_mul(R, w.normal);
    const double base = dot(s.pos[p] - w.point, w.normal);
    for (int i = 0; i < t.count(); ++i) {
      if (plane && base + dot(nb, off[i]) - t.radius[i] >= cut + 1e-9) continue;
      double ks;
      if (!sphere_wall_stiffness(law.wall_coeffs(t.kind[i]), law.shape, static_cast<int>(w.type), w.point, w.normal,
                                 w.radius, s.pos[p] + R * off[i], t.radius[i], ks))
        continue;
      any = true;
      k += ks;
    }
    k_of[p] = k;
    touches[p] = any;
  }
  double k = 0;
  int n = 0;
  for (int p = 0; p < n_plate; ++p) {
    k += k_of[p];
    n += touches[p];
  }
  if (touching) *touching = n;
  return k;
}

ServoController::ServoController(const StageConfig& st, const PlateletTemplate& t, const LawTable& law, ServoState& state)
    : state_(state) {
  settings_.alpha = st.servo_alpha;
  settings_.speed_fraction = st.servo_speed_fraction;
  settings_.inertial_cap = st.servo_inertial_cap;
  settings_.interval = st.servo_interval;
  settings_.band = st.servo_band;
  settings_.filter = st.servo_filter;
  ff_equilibrium(t, law, s0_, k_ff_);
  limits_ = servo_limits(settings_, s0_, k_ff_, t.mass);
}

double ServoController::update(double contact_stiffness, const Wall& top, double target, double sigma, double gap,
                               double area, double rho, double diameter, double period, double sigma_check) {
  ServoState& s = state_;
  s.stiffness = contact_stiffness;
  s.vmax = servo_speed_limit(settings_, limits_, target, gap, rho, diameter);
  if (!std::isnan(sigma_check)) {
    // The sample's own stiffness, measured from the last check: k_s = A dsigma / dz (dz into the sample), from
    // the stresses averaged over the check intervals (one period's stress vibrates too much to difference).
    const double z = top.point.z;
    if (s.ks > -0.5 || s.z_prev != 0) {
      const double dz = s.z_prev - z;
      if (std::fabs(dz) > 1e-7) {
        const double km = std::max(0.0, (sigma_check - s.sigma_prev) / dz) * area;
        s.ks = s.ks < 0 ? km : 0.5 * (s.ks + km);
      }
    }
    s.z_prev = z;
    s.sigma_prev = sigma_check;
  }
  const double tau = filter_time();
  s.sigma_filtered = servo_filter_step(s.sigma_filtered, sigma, period, tau);
  // The measured sample stiffness is trusted only while the platen bears a good part of the target;
  // approaching (through the attractive well, or with no load) the contact stiffness rules, and the servo acts
  // on each period's stress as before the filter: the vibration the filter guards against is the loaded
  // platen's, and while approaching the filter would either lag (a stiff stack overshot its target by 39 %,
  // Servo.ReachesTheTargetWithBoundedOvershootOnAStack) or, with its gain bound, hold the platen far below its
  // speed limit in a loose sample (case B, 194 us into its 0.2 kPa target: e 7.49, sigma 0.03 kPa, where the
  // servo without the filter had met it after 140 us).
  const bool bearing = s.sigma_filtered > 0.25 * target;
  const double k_eff = servo_effective_stiffness(s.stiffness, bearing ? s.ks : -1.0);
  s.speed = bearing ? servo_speed(settings_, s.vmax, target, s.sigma_filtered, area, k_eff, period, tau)
                    : servo_speed(settings_, s.vmax, target, sigma, area, k_eff, period);
  return s.speed;
}

}  // namespace claydem
