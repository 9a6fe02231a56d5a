// The platen servo of the compression stages (design section 4, paper section 3.1).
//
// The top platen moves along its normal (positive speed = into the sample). Every `interval` steps the
// servo reads the platen's mean normal stress sigma over those steps and sets
//
//     v = clamp(G (target - sigma), -v_max, +v_max)
//
// Gain: G = alpha * A / (k_w * T_s)   (um/us per kPa)
//   A     platen area (um^2); T_s = interval * dt, the servo period (us);
//   k_w   the stiffness the platen works against (nN/um): k_w = clamp(k_s, 1e-3 k_c, k_c), where
//         k_c is the platen's contact tangent stiffness, the sum over its sphere-wall interactions of the law's
//         sphere-level stiffness -dF/dr at their separations (stiffening terms only), an upper bound, and
//         k_s = A dsigma/dz the sample's stiffness measured between the last two checks, used only while
//         the platen carries more than a quarter of the target (else, or none measured yet: k_w = k_c).
//         Moving the platen by dz changes its load by about k_w dz, so in one servo period the stress error
//         shrinks by the fraction alpha (alpha < 2 is stable; 0.5 halves it). A loose sample is far softer
//         than its contacts (k_s << k_c), and the platen then moves at the speed limit until it bears load;
//         with no contact (k_c = 0) it moves at the speed limit.
//   and, for loose samples whose measured stiffness lags behind the platen, G <= v_max / (band * target):
//   within band * target of the target the platen slows in proportion to the error.
// Filter: while the platen bears more than a quarter of the target (its filtered stress above target / 4),
//   sigma is the platen stress low-pass filtered over the servo updates, an exponential mean with time
//   constant tau_f = filter * T_c, and G <= A / (4 k_w tau_f), the gain that leaves the filtered loop (platen
//   speed -> stress -> filter) critically damped against stiffness k_w; approaching, each period's stress.
//   Why: at low targets the stress of a
//   few platen contacts vibrates by about the target within a few servo periods (case B at 0.2 kPa, sampled
//   every 0.01 us: std 0.13 kPa, -0.42 ... +0.64 kPa, docs/speed-accuracy.md), and a servo acting on each period's
//   stress drove the platen at its speed limit on that vibration without end. filter = 0: no filter (each
//   period's mean stress, as before session 9).
//   The sample stiffness k_s is measured from the stress averaged over each check interval, not one period's.
// Speed limit: v_max = speed_fraction * s0 / T_c, T_c = 2 pi sqrt(m / k_FF): the platen advances at most
//   that fraction of the FF equilibrium gap s0 in one period of a platelet on a FF contact of platelet-level
//   stiffness k_FF (the time-step estimate's stiffness), so contacts can follow it. Optionally also
//   v_max <= inertial_cap * H * sqrt(target / rho) / d, which keeps the inertial number
//   I = (v / H) d sqrt(rho / sigma) below inertial_cap (H sample height, d platelet diameter, rho the
//   scaled solid density).
#pragma once
#include "case.hpp"
#include "stages/servo_state.hpp"
#include "timestep.hpp"  // ff_equilibrium
#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

struct ServoSettings {
  double alpha = 0.5;
  double speed_fraction = 0.1;
  double inertial_cap = 0;  // 0: off
  int interval = 20;        // steps between updates
  double band = 0.5;        // relative error below which the platen slows (G <= v_max / (band target))
  double filter = kDefaultServoFilter;  // the stress filter's time constant in contact periods T_c (0: off)
};

struct ServoLimits {
  double v_max_contact = 0;  // um/us, speed_fraction * s0 / T_c
  double contact_period = 0; // us, T_c
};

ServoLimits servo_limits(const ServoSettings& s, double s0, double k_ff, double mass);

// The platelet-level FF equilibrium s0 (the closest zero of the FF curve, found scanning outwards from the
// close-range repulsion, so an outer zero before a long-range hump is never taken) and the FF stiffness
// -dF/ds at 0.75 s0 (nN/um), for the speed limit.

// Speed limit for one target: the contact limit, and the inertial cap if set.
double servo_speed_limit(const ServoSettings& s, const ServoLimits& l, double target, double height, double rho,
                         double diameter);

// k_w from the contact stiffness k_c and the measured sample stiffness k_s (< 0: not measured yet).
double servo_effective_stiffness(double k_contact, double k_sample);

// One update: the new platen speed (positive = into the sample) from the (filtered) stress sigma; filter_time
// tau_f in us (0: no filter bound on the gain).
double servo_speed(const ServoSettings& s, double v_max, double target, double sigma, double area, double k_wall,
                   double period, double filter_time = 0);

// The filtered stress after one servo period of mean stress sigma: an exponential mean with time constant
// filter_time (us; 0 or a first sample, NaN, gives sigma itself).
double servo_filter_step(double filtered, double sigma, double period, double filter_time);

// Tangent stiffness of one wall against the platelets (nN/um) and the number of platelets touching it.
double wall_tangent_stiffness(const PlateletTemplate& t, const LawTable& law, const PlateletState& s,
                              const Wall& w, int* touching = nullptr);

// One compress stage's servo: its settings and limits (from the stage, the template and the law) and the
// update rule above, working on a ServoState (the run's RunProgress::servo, so that checkpoints hold it).
class ServoController {
 public:
  ServoController(const StageConfig& st, const PlateletTemplate& t, const LawTable& law, ServoState& state);
  const ServoSettings& settings() const { return settings_; }
  const ServoLimits& limits() const { return limits_; }
  double s0() const { return s0_; }       // um, FF equilibrium
  double k_ff() const { return k_ff_; }   // nN/um, platelet-level FF stiffness
  // A new stage: no sample stiffness measured yet.
  void reset() { state_.new_stage(); }
  // One update, every settings().interval steps: the platen's contact stiffness `contact_stiffness` (nN/um,
  // wall_tangent_stiffness of the platen, or the backend's Backend::wall_stiffness, the same sum), the speed
  // limit for `target` at platen gap `gap`, at a check (`sigma_check` not NaN: the mean stress over the check
  // interval) the sample's stiffness from the last check (area * dsigma / dz), and the new platen speed from
  // the filtered mean stress `sigma` (kPa) over the last period. Returns the new speed (also state().speed).
  double update(double contact_stiffness, const Wall& top, double target, double sigma, double gap, double area,
                double rho, double diameter, double period, double sigma_check);
  double filter_time() const { return settings_.filter * limits_.contact_period; }  // us
  const ServoState& state() const { return state_; }

 private:
  ServoSettings settings_;
  ServoLimits limits_;
  double s0_ = 0, k_ff_ = 0;
  ServoState& state_;
};

}  // namespace claydem
