// The compress stage: the servo (host/stages/servo.hpp) drives the top platen to each target of the
// programme in turn, until the platen stress is within tolerance of it and the sample in equilibrium for
// `consecutive` checks, or max_time passes per target. Its keys, its description, the platen's approach and
// its loop.
#include <algorithm>
#include <cmath>
#include <iostream>

#include <fmt/format.h>

#include "simulation.hpp"
#include "stages/servo.hpp"
#include "stages/stage_config.hpp"
#include "stages/stage_types.hpp"
#include "stages/stage_util.hpp"

namespace claydem {

void read_compress_keys(const CaseReader& r, StageConfig& st) {
  // Per target: the hard limit on simulated time.
  st.max_time = r.number("max_time", std::nullopt, 0.0, 1e12, "us (per target of the programme)", true);
  const bool has_list = r.has("targets");
  const bool has_series = r.has("sigma_start") || r.has("sigma_end") || r.has("ratio");
  if (has_list && has_series)
    r.fail("targets", "give either targets = [...] or sigma_start/sigma_end/ratio, not both");
  if (!has_list && !has_series)
    r.fail("targets", "missing: a compress stage needs targets = [kPa, ...] or sigma_start, sigma_end (and ratio)");
  if (has_list) {
    st.programme = r.numbers("targets", 1, 10000, 1e-9, 1e9, "kPa");
    for (size_t k = 1; k < st.programme.size(); ++k)
      if (st.programme[k] == st.programme[k - 1])
        r.fail("targets[" + std::to_string(k) + "]", "repeats the previous target " + fmt_num(st.programme[k]) + " kPa");
  } else {
    const double s0 = r.number("sigma_start", std::nullopt, 0.0, 1e9, "kPa", true);
    const double s1 = r.number("sigma_end", std::nullopt, 0.0, 1e9, "kPa", true);
    const double q = r.number("ratio", s1 >= s0 ? 2.0 : 0.5, 0.0, 1e3, "(target multiplier per step, != 1)", true);
    if (q == 1.0) r.fail("ratio", "= 1 never reaches sigma_end; use e.g. 2 (loading) or 0.5 (unloading)");
    if (s1 > s0 && q < 1) r.fail("ratio", "= " + fmt_num(q) + " < 1 but sigma_end > sigma_start: loading needs ratio > 1");
    if (s1 < s0 && q > 1) r.fail("ratio", "= " + fmt_num(q) + " > 1 but sigma_end < sigma_start: unloading needs ratio < 1");
    st.programme = s0 == s1 ? std::vector<double>{s0} : geometric_programme(s0, s1, q);
  }
  st.tolerance = r.number("tolerance", 0.02, 0.0, 1.0, "(relative stress tolerance)", true, true);
  st.unbalanced = r.number("unbalanced", 0.01, 0.0, 10.0, "(unbalanced-force ratio)", true);
  st.consecutive = static_cast<int>(r.integer("consecutive", 5, 1, 1000000));
  r.section("servo");
  st.servo_alpha = r.number("servo.alpha", 0.5, 0.0, 2.0, "(fraction of the stable gain)", true);
  st.servo_speed_fraction =
      r.number("servo.speed_fraction", 0.1, 0.0, 10.0, "(of s0 per contact period)", true);
  st.servo_inertial_cap = r.number("servo.inertial_cap", 0.0, 0.0, 10.0, "(inertial number; 0: off)");
  st.servo_interval = static_cast<int>(r.integer("servo.interval", 20, 1, 1000000));
  st.servo_band = r.number("servo.band", 0.5, 0.0, 100.0, "(relative stress error; 0: off)");
  st.approach_gap = r.number("approach_gap", 0.02, 0.0, 1e4, "um (0: no approach)");
}

std::string compress_start_lines(const StageConfig& st, const Dynamics& dyn) {
  return fmt::format("[{}] compress: dt {:.3e} us, {} targets {:.4g} .. {:.4g} kPa, local damping {}; equilibrium "
                     "when |sigma - target| <= {} target and unbalanced < {} for {} checks of {} us; up to {} us "
                     "per target\n",
                     st.name, dyn.dt, st.programme.size(), st.programme.front(), st.programme.back(),
                     st.local_damping, st.tolerance, st.unbalanced, st.consecutive, st.check_interval, st.max_time);
}

std::string compress_summary(const StageConfig& st) {
  return fmt::format(", {} targets; equilibrium: |sigma - target| <= {} target and unbalanced < {} for {} checks of {} us; "
                     "servo alpha {}, speed_fraction {}, inertial_cap {}, every {} steps\n",
                     st.programme.size(), st.tolerance, st.unbalanced, st.consecutive, st.check_interval, st.servo_alpha,
                     st.servo_speed_fraction, st.servo_inertial_cap, st.servo_interval);
}

// Before the first target the top platen is lowered (touching nothing) to the sediment top + approach_gap.
void Simulation::approach_top_platen(const StageConfig& st) {
  if (st.approach_gap <= 0) return;
  auto walls = backend_->walls();
  const int top = wall_index(walls, "top");
  PlateletState s;
  backend_->download(s);
  const double h = sediment_height(s) + st.approach_gap;
  if (top >= 0 && walls[top].point.z > h) {
    if (!opt_.quiet)
      std::cout << fmt::format("[{}] top platen lowered from z = {:.4f} um to the sediment top + {} um: z = {:.4f} um\n",
                               st.name, walls[top].point.z, st.approach_gap, h);
    walls[top].point.z = h;
    walls[top].speed = 0;
    backend_->set_walls(walls);
  }
}

bool Simulation::run_compress(const StageConfig& st, int index) {
  const Dynamics dyn = dynamics(st);
  ServoController servo(st, tmpl_, law_, progress_.servo);  // its state lives in progress_ (checkpoints)
  const ServoSettings& ss = servo.settings();
  const ServoLimits& lim = servo.limits();
  if (!progress_.stage_started && !opt_.quiet)
    std::cout << fmt::format("[{}] servo: s0 {:.5f} um, k_FF {:.4g} nN/um, T_c {:.4g} us -> speed limit {:.4g} um/us; gain "
                             "alpha A / (k_w {} steps dt)\n", st.name, servo.s0(), servo.k_ff(), lim.contact_period,
                             lim.v_max_contact, ss.interval);
  if (!progress_.stage_started) begin_stage(st, index);
  const long long check_steps = steps_for(st.check_interval, dyn.dt);
  const long long servo_steps = ss.interval;
  const long long max_steps = steps_for(st.max_time, dyn.dt);
  const double area = platen_area();
  const double rho = case_.platelet.density * case_.speed.density_scale;
  const double period = servo_steps * dyn.dt;
  const int top = wall_index(backend_->walls(), "top");
  last_check_wall_ = wall_now();
  StepReport r = backend_->report();
  for (; progress_.target < static_cast<int>(st.programme.size());) {
    const double target = st.programme[progress_.target];
    current_target_ = target;
    if (progress_.target_step0 < 0) {
      progress_.target_step0 = progress_.step;
      progress_.target_time0 = progress_.time;
      progress_.target_wall = 0;
      progress_.calm_checks = 0;
    }
    bool met = false;
    double sig_acc = 0, last_check_sigma = progress_.last_sigma;
    int sig_n = 0;
    for (;;) {
      const long long done = progress_.step - progress_.target_step0;
      if (done >= max_steps) break;
      const long long next = std::min({(done / check_steps + 1) * check_steps, (done / servo_steps + 1) * servo_steps, max_steps});
      r = advance_guarded(static_cast<int>(next - done), st, dyn);
      progress_.step = progress_.target_step0 + next;
      progress_.time = progress_.target_time0 + next * dyn.dt;
      const bool check = next % check_steps == 0 || next == max_steps;
      if (next % servo_steps != 0 && !check) continue;
      if (check) guard_at_check(st, dyn, r);
      // Servo update.
      const double sigma = sigma_top(r);
      progress_.last_sigma = sigma;
      sig_acc += sigma;
      ++sig_n;
      {
        PlateletState s;
        backend_->download(s);
        auto walls = backend_->walls();
        walls[top].speed = servo.update(s, walls[top], target, sigma, platen_gap(), area, rho, case_.platelet.diameter,
                                        period, check);
        backend_->set_walls(walls);
      }
      if (!check) {
        heartbeat(st);
        continue;
      }
      // The equilibrium test uses the platen stress averaged over the servo periods since the last check,
      // which filters the ringing of a dynamic sample (reset at every check, so checkpoints need not hold it).
      const double sigma_check = sig_n > 0 ? sig_acc / sig_n : sigma;
      sig_acc = 0;
      sig_n = 0;
      last_check_sigma = sigma_check;
      const double I = inertial_number(progress_.servo.speed, platen_gap(), case_.platelet.diameter, rho, target);
      if (I > progress_.max_inertial) {
        if (I > case_.fidelity.inertial_number && progress_.max_inertial <= case_.fidelity.inertial_number && !opt_.quiet)
          std::cout << fmt::format("[{}] FIDELITY WARNING: inertial number {:.3e} > {} at target {:.4g} kPa: loading is not "
                                   "quasi-static (servo.speed_fraction {}, density_scale {})\n",
                                   st.name, I, case_.fidelity.inertial_number, target, st.servo_speed_fraction,
                                   case_.speed.density_scale)
                    << std::flush;
        progress_.max_inertial = I;
        progress_.max_inertial_sigma = target;
      }
      const bool eq = std::fabs(sigma_check - target) <= st.tolerance * target && r.unbalanced_ratio() < st.unbalanced;
      progress_.calm_checks = eq ? progress_.calm_checks + 1 : 0;
      if (progress_.calm_checks >= st.consecutive) {
        met = true;
        break;
      }
      if (next == max_steps) break;
      // ETA (steps): the mean of the completed targets of this stage for each target left, else the limit.
      double eta = static_cast<double>(max_steps - next);
      long long n_done = 0, s_done = 0;
      for (const auto& res : progress_.results)
        if (res.type == "compress" && res.name.rfind(st.name + "@", 0) == 0) { ++n_done; s_done += res.steps; }
      if (n_done > 0)
        eta = std::max(0.0, static_cast<double>(s_done) / n_done * (st.programme.size() - progress_.target) - next);
      if (!at_check(st, index, r, eta, sigma_check)) return false;
    }
    // Target end: the platen stops; the next target starts from rest.
    auto walls = backend_->walls();
    walls[top].speed = 0;
    backend_->set_walls(walls);
    StageResult res;
    res.name = fmt::format("{}@{}kPa", st.name, target);
    res.target = target;
    res.criterion_met = met;
    res.steps = progress_.step - progress_.target_step0;
    res.sim_time = progress_.time - progress_.target_time0;
    res.sigma_top = last_check_sigma;  // the mean over the last check interval
    end_stage(st, index, res, r);
    write_snapshot(fmt::format("{}_{}kPa", st.name, target));
    progress_.target += 1;
    progress_.target_step0 = -1;
    progress_.servo.speed = 0;
    if (progress_.target >= static_cast<int>(st.programme.size())) {
      progress_.stage = index + 1;
      progress_.stage_started = false;
    }
    refresh_lists();
    backend_->advance(0, dyn);
    save_checkpoint(progress_.stage > index ? "stage end" : "target end", res.name,
                    progress_.stage > index ? st.name : std::string());
    if (stop_request()) {
      if (!opt_.quiet)
        std::cout << fmt::format("claydem: stopped on signal {}; continue with: claydem run CASE --resume {}\n", stop_request(),
                                 out_dir_);
      return false;
    }
  }
  current_target_ = 0;
  return true;
}

}  // namespace claydem
