// The compress stage: the servo (host/stages/servo.hpp) drives the top platen to each target of the
// programme in turn, until the platen stress is within tolerance of it and the sample in equilibrium for
// `consecutive` checks, or max_time passes per target. Its keys, its description, the platen's approach and
// its loop (a StageType, host/stages/stage_type.hpp).
#include <algorithm>
#include <cmath>
#include <iostream>
#include <limits>
#include <sstream>

#include <fmt/format.h>

#include "stages/servo.hpp"
#include "stages/stage_config.hpp"
#include "stages/stage_type.hpp"
#include "stages/stage_util.hpp"
#include "stop.hpp"

namespace claydem {

namespace {

// Before the first target the top platen is lowered (touching nothing) to the sediment top + approach_gap.
void approach_top_platen(StageContext& ctx, const StageConfig& st) {
  if (st.approach_gap <= 0) return;
  Backend& backend = ctx.backend();
  auto walls = backend.walls();
  const int top = wall_index(walls, "top");
  PlateletState s;
  backend.download(s);
  const double h = ctx.sediment_height(s) + st.approach_gap;
  if (top >= 0 && walls[top].point.z > h) {
    if (!ctx.quiet())
      std::cout << fmt::format("[{}] top platen lowered from z = {:.4f} um to the sediment top + {} um: z = {:.4f} um\n",
                               st.name, walls[top].point.z, st.approach_gap, h);
    walls[top].point.z = h;
    walls[top].speed = 0;
    backend.set_walls(walls);
  }
}

// Results of this stage's completed targets: how many, their steps and wall seconds (for the ETAs).
struct TargetsDone {
  long long n = 0, steps = 0;
  double wall = 0;
};
TargetsDone targets_done(const RunProgress& p, const StageConfig& st) {
  TargetsDone d;
  for (const auto& res : p.results)
    if (res.type == st.type && res.name.rfind(st.name + "@", 0) == 0) {
      ++d.n;
      d.steps += res.steps;
      d.wall += res.wall_seconds;
    }
  return d;
}

// While a compress stage runs, the backend forms the platen's contact stiffness with each advance's state, where it
// can (Backend::stiffness_wall), for the servo; not after it.
struct StiffnessWall {
  Backend& backend;
  StiffnessWall(Backend& b, int wall) : backend(b) { backend.stiffness_wall(wall); }
  ~StiffnessWall() { backend.stiffness_wall(-1); }
  StiffnessWall(const StiffnessWall&) = delete;
  StiffnessWall& operator=(const StiffnessWall&) = delete;
};

class CompressStage final : public StageType {
 public:
  std::string name() const override { return "compress"; }

  double default_local_damping() const override { return 0.02; }  // the paper loads with 0.02

  void read_keys(const CaseReader& r, StageConfig& st) const override {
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
    st.servo_filter = r.number("servo.filter", kDefaultServoFilter, 0.0, 1e6, "(stress filter time constant in contact periods; 0: off)");
    st.approach_gap = r.number("approach_gap", 0.02, 0.0, 1e4, "um (0: no approach)");
  }

  std::vector<std::pair<std::string, double>> speed_options(const StageConfig& st) const override {
    // inertial_cap 0 means no cap at all: unbounded inertial number.
    return {{"tolerance", st.tolerance},
            {"consecutive", st.consecutive},
            {"servo.speed_fraction", st.servo_speed_fraction},
            {"servo.inertial_cap", st.servo_inertial_cap > 0 ? st.servo_inertial_cap : 1e300}};
  }

  bool needs_top_platen() const override { return true; }

  std::string header_options(const StageConfig& st) const override {
    std::ostringstream o;
    o << ", tolerance " << st.tolerance << ", unbalanced " << st.unbalanced << " x" << st.consecutive;
    return o.str();
  }

  std::string start_lines(const Case&, const StageConfig& st, const Dynamics& dyn, int, int) const override {
    return fmt::format("[{}] compress: dt {:.3e} us, {} targets {:.4g} .. {:.4g} kPa, local damping {}; equilibrium "
                       "when |sigma - target| <= {} target and unbalanced < {} for {} checks of {} us; up to {} us "
                       "per target\n",
                       st.name, dyn.dt, st.programme.size(), st.programme.front(), st.programme.back(),
                       st.local_damping, st.tolerance, st.unbalanced, st.consecutive, st.check_interval, st.max_time);
  }

  std::string summary(const StageConfig& st) const override {
    return fmt::format(", {} targets; equilibrium: |sigma - target| <= {} target and unbalanced < {} for {} checks of {} us; "
                       "servo alpha {}, speed_fraction {}, inertial_cap {}, filter {} T_c, every {} steps\n",
                       st.programme.size(), st.tolerance, st.unbalanced, st.consecutive, st.check_interval, st.servo_alpha,
                       st.servo_speed_fraction, st.servo_inertial_cap, st.servo_filter, st.servo_interval);
  }

  // Quasi-static loading: the largest inertial number against the fidelity threshold.
  std::string run_fidelity(const Case& c, const RunProgress& p, const LawBarriers&) const override {
    return fmt::format("loading: largest inertial number {:.3e} (at target {:.4g} kPa); threshold {}: {}\n", p.max_inertial,
                       p.max_inertial_sigma, c.fidelity.inertial_number,
                       inertial_number_exceeds(p.max_inertial, c.fidelity.inertial_number)
                           ? "WARNING: loading is not quasi-static (lower servo.speed_fraction or set servo.inertial_cap)"
                           : "ok");
  }

  std::string resume_position(const RunProgress& p) const override { return fmt::format(", target {}", p.target + 1); }

  bool run(StageContext& ctx, const StageConfig& st, int index) const override;

  void prepare(StageContext& ctx, const StageConfig& st) const override { approach_top_platen(ctx, st); }

  // The stress against the target, and an ETA from the wall time of this stage's completed targets.
  CheckLine check_line(StageContext& ctx, const StageConfig& st, const StepReport& r, double,
                       CheckTrend&) const override {
    const RunProgress& p = ctx.run_progress();
    const double target = ctx.target(), sigma = ctx.sigma_top(r);
    const double gap = ctx.platen_gap();
    CheckLine line;
    const TargetsDone done = targets_done(p, st);
    if (done.n > 0) {
      const double left = done.wall / done.n * (st.programme.size() - p.target) - p.target_wall;
      line.eta = fmt::format("ETA ~{} ({} targets done)", fmt_seconds(std::max(0.0, left)), done.n);
    }
    line.text = fmt::format("[{}] step {} t {:.5g} us | target {}/{} | sigma {:.4g} kPa (target {:.4g} +- {:.3g}) | "
                            "unbal {:.3f} (< {:.3g}) | in band {}/{} | v {:+.3e} um/us | e {:.3f}",
                            st.name, p.step, p.time, p.target + 1, st.programme.size(), sigma, target,
                            st.tolerance * target, r.unbalanced_ratio(), st.unbalanced, p.calm_checks, st.consecutive,
                            p.servo.speed, gap > 0 ? ctx.void_ratio(gap) : 0.0);
    return line;
  }

  // Per target: its own wall time, the platen stress the loop measured (the mean over the last check
  // interval, set by the loop), the void ratio between the platens.
  void complete_result(StageContext& ctx, StageResult& res, const StepReport&, const PlateletState&) const override {
    res.wall_seconds = ctx.run_progress().target_wall;
    const double gap = ctx.platen_gap();
    res.void_ratio = gap > 0 ? ctx.void_ratio(gap) : 0.0;
  }

  std::string met_wording() const override { return "in equilibrium"; }

  std::string divergence_options(const StageConfig& st) const override {
    return fmt::format(", servo.speed_fraction {}, servo.inertial_cap {}", st.servo_speed_fraction, st.servo_inertial_cap);
  }

  bool under_load() const override { return true; }
};

bool CompressStage::run(StageContext& ctx, const StageConfig& st, int index) const {
  const Case& c = ctx.config();
  RunProgress& p = ctx.run_progress();
  Backend& backend = ctx.backend();
  const Dynamics dyn = ctx.dynamics(st);
  ServoController servo(st, ctx.tmpl(), ctx.law(), p.servo);  // its state lives in RunProgress (checkpoints)
  const ServoSettings& ss = servo.settings();
  const ServoLimits& lim = servo.limits();
  if (!p.stage_started && !ctx.quiet())
    std::cout << fmt::format("[{}] servo: s0 {:.5f} um, k_FF {:.4g} nN/um, T_c {:.4g} us -> speed limit {:.4g} um/us; gain "
                             "alpha A / (k_w {} steps dt), stress filter {:.4g} us\n", st.name, servo.s0(), servo.k_ff(),
                             lim.contact_period, lim.v_max_contact, ss.interval, servo.filter_time());
  if (!p.stage_started) ctx.begin_stage(st, index);
  const long long check_steps = steps_for(st.check_interval, dyn.dt);
  const long long servo_steps = ss.interval;
  const long long max_steps = steps_for(st.max_time, dyn.dt);
  const double area = ctx.platen_area();
  const double rho = c.platelet.density * c.speed.density_scale;
  const double period = servo_steps * dyn.dt;
  const int top = wall_index(backend.walls(), "top");
  const StiffnessWall servo_wall(backend, top);
  ctx.start_check_clock();
  StepReport r = backend.report();
  // Downloaded every servo period where the backend does not form the platen stiffness itself (the CPU backend): kept
  // across periods so its arrays are not allocated anew each time (at full size six arrays of 3628 entries every 20
  // steps).
  PlateletState servo_state;
  for (; p.target < static_cast<int>(st.programme.size());) {
    const double target = st.programme[p.target];
    ctx.set_target(target);
    if (p.target_step0 < 0) {
      p.target_step0 = p.step;
      p.target_time0 = p.time;
      p.target_wall = 0;
      p.calm_checks = 0;
      p.servo.new_target();
    }
    bool met = false;
    double sig_acc = 0, last_check_sigma = p.last_sigma;
    int sig_n = 0;
    for (;;) {
      const long long done = p.step - p.target_step0;
      if (done >= max_steps) break;
      const long long next = std::min({(done / check_steps + 1) * check_steps, (done / servo_steps + 1) * servo_steps, max_steps});
      r = ctx.advance_guarded(static_cast<int>(next - done), st, dyn);
      p.step = p.target_step0 + next;
      p.time = p.target_time0 + next * dyn.dt;
      const bool check = next % check_steps == 0 || next == max_steps;
      if (next % servo_steps != 0 && !check) continue;
      if (check) ctx.guard_at_check(st, dyn, r);
      // The equilibrium test uses the platen stress averaged over the servo periods since the last check,
      // which filters the ringing of a dynamic sample (reset at every check, so checkpoints need not hold it);
      // the servo measures the sample's stiffness from it.
      const double sigma = ctx.sigma_top(r);
      p.last_sigma = sigma;
      sig_acc += sigma;
      ++sig_n;
      double sigma_check = std::numeric_limits<double>::quiet_NaN();
      if (check) {
        sigma_check = sig_acc / sig_n;
        sig_acc = 0;
        sig_n = 0;
        last_check_sigma = sigma_check;
      }
      {  // Servo update: the platen's contact stiffness from the backend where it forms it beside its state (no
         // download), else from the downloaded platelets.
        auto walls = backend.walls();
        double k_contact = backend.wall_stiffness(top);
        if (std::isnan(k_contact)) {
          backend.download(servo_state);
          k_contact = wall_tangent_stiffness(ctx.tmpl(), ctx.law(), servo_state, walls[top]);
        }
        walls[top].speed = servo.update(k_contact, walls[top], target, sigma, ctx.platen_gap(), area, rho,
                                        c.platelet.diameter, period, sigma_check);
        backend.set_walls(walls);
      }
      if (!check) {
        ctx.heartbeat(st);
        continue;
      }
      const double I = inertial_number(p.servo.speed, ctx.platen_gap(), c.platelet.diameter, rho, target);
      if (I > p.max_inertial) {
        if (inertial_number_exceeds(I, c.fidelity.inertial_number) &&
            !inertial_number_exceeds(p.max_inertial, c.fidelity.inertial_number) && !ctx.quiet())
          std::cout << fmt::format("[{}] FIDELITY WARNING: inertial number {:.3e} > {} at target {:.4g} kPa: loading is not "
                                   "quasi-static (servo.speed_fraction {}, density_scale {})\n",
                                   st.name, I, c.fidelity.inertial_number, target, st.servo_speed_fraction,
                                   c.speed.density_scale)
                    << std::flush;
        p.max_inertial = I;
        p.max_inertial_sigma = target;
      }
      const bool eq = std::fabs(sigma_check - target) <= st.tolerance * target && r.unbalanced_ratio() < st.unbalanced;
      p.calm_checks = eq ? p.calm_checks + 1 : 0;
      if (p.calm_checks >= st.consecutive) {
        met = true;
        break;
      }
      if (next == max_steps) break;
      // ETA (steps): the mean of the completed targets of this stage for each target left, else the limit.
      double eta = static_cast<double>(max_steps - next);
      const TargetsDone d = targets_done(p, st);
      if (d.n > 0) eta = std::max(0.0, static_cast<double>(d.steps) / d.n * (st.programme.size() - p.target) - next);
      CheckInfo criterion;
      criterion.target_index = p.target;
      criterion.target = target;
      criterion.sigma_top = sigma_check;
      criterion.tolerance = st.tolerance;
      criterion.calm_needed = st.consecutive;
      if (!ctx.at_check(st, index, r, eta, criterion)) return false;
    }
    // Target end: the platen stops; the next target starts from rest.
    auto walls = backend.walls();
    walls[top].speed = 0;
    backend.set_walls(walls);
    StageResult res;
    res.name = fmt::format("{}@{}kPa", st.name, target);
    res.target = target;
    res.criterion_met = met;
    res.steps = p.step - p.target_step0;
    res.sim_time = p.time - p.target_time0;
    res.sigma_top = last_check_sigma;  // the mean over the last check interval
    ctx.end_stage(st, index, res, r);
    ctx.write_snapshot(fmt::format("{}_{}kPa", st.name, target));
    p.target += 1;
    p.target_step0 = -1;
    p.servo.speed = 0;
    if (p.target >= static_cast<int>(st.programme.size())) {
      p.stage = index + 1;
      p.stage_started = false;
    }
    ctx.refresh_lists();
    backend.advance(0, dyn);
    ctx.save_checkpoint(p.stage > index ? "stage end" : "target end", res.name, p.stage > index ? st.name : std::string());
    if (stop_request()) {
      if (!ctx.quiet())
        std::cout << fmt::format("claydem: stopped on signal {}; continue with: claydem run CASE --resume {}\n", stop_request(),
                                 ctx.out_dir());
      return false;
    }
  }
  ctx.set_target(0);
  return true;
}

}  // namespace

const StageType& compress_stage_type() {
  static const CompressStage t;
  return t;
}

}  // namespace claydem
