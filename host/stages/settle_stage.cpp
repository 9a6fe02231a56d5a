// The settle stage: platelets fall and come to rest under gravity (or not), with periodic velocity scaling
// (the paper's mechanism; scale_factor every scale_interval, by default the paper's x0.99 every 100 us) and
// optional damping, until the settle criterion (host/stages/settle_criterion.hpp) holds
// for `window` checks in a row or max_time passes. Its keys, its description and its loop (a StageType,
// host/stages/stage_type.hpp).
#include <algorithm>
#include <cmath>
#include <iostream>
#include <sstream>

#include <fmt/format.h>

#include "analysis/analysis.hpp"
#include "stages/settle_criterion.hpp"
#include "stages/stage_type.hpp"
#include "stages/stage_util.hpp"

namespace claydem {

namespace {

class SettleStage final : public StageType {
 public:
  std::string name() const override { return "settle"; }

  void read_keys(const CaseReader& r, StageConfig& st) const override {
    st.max_time = r.number("max_time", std::nullopt, 0.0, 1e12, "us", true);
    st.scale_factor = r.number("scale_factor", 0.99, 0.0, 1.0, "(velocity multiplier)", true);
    st.scale_interval = r.number("scale_interval", 100.0, 0.0, 1e12, "us", true);
    st.ke_per_platelet = r.number("ke_per_platelet", 1e-9, 0.0, 1e12, "fJ");
    st.max_speed = r.number("max_speed", 1e-4, 0.0, 1e6, "um/us");
    st.window = static_cast<int>(r.integer("window", 3, 1, 1000000));
    // Mechanical equilibrium, not only slowness (issue 11): at rest before the fall, a sample is slow too.
    st.unbalanced = r.number("unbalanced", 0.01, 0.0, 10.0, "(unbalanced-force ratio)", true);
    st.supported = r.boolean("supported", true);
    if (r.has("min_time"))
      st.min_time = r.number("min_time", std::nullopt, 0.0, 1e12, "us (absent: the fall time over the mean spacing)");
  }

  std::vector<std::pair<std::string, double>> speed_options(const StageConfig& st) const override {
    return {{"drag", settle_drag(st)}, {"ke_per_platelet", st.ke_per_platelet}, {"max_speed", st.max_speed}};
  }

  // Impacts while settling are compared with the law's barriers.
  bool needs_barriers() const override { return true; }

  std::string header_options(const StageConfig& st) const override {
    std::ostringstream o;
    o << ", scale " << st.scale_factor << " every " << st.scale_interval << " us";
    return o.str();
  }

  std::string start_lines(const Case& c, const StageConfig& st, const Dynamics& dyn, int walls,
                          int platelets) const override {
    std::string out = fmt::format("[{}] settle: dt {:.3e} us, up to {} us; velocities x{} every {} us; settled when "
                                  "KE/platelet < {:.1e} fJ, max speed < {:.1e} um/us, unbalanced < {}{} for {} checks of "
                                  "{} us, after at least {:.4g} us ({})\n",
                                  st.name, dyn.dt, st.max_time, st.scale_factor, st.scale_interval, st.ke_per_platelet,
                                  st.max_speed, st.unbalanced,
                                  support_required(c, st, walls) ? " and every platelet supported (contact chain to a wall)"
                                                                 : "",
                                  st.window, st.check_interval, settle_min_time(c, st, platelets),
                                  st.min_time >= 0 ? "min_time" : "fall time over the mean platelet spacing");
    if (st.max_time < settle_min_time(c, st, platelets))
      out += fmt::format("[{}] WARNING: max_time {} us is below the minimum time: this stage cannot settle (the "
                         "fidelity report names it)\n", st.name, st.max_time);
    return out;
  }

  std::string summary(const StageConfig& st) const override {
    return fmt::format(", velocity scaling {} every {} us (= drag {:.4g} 1/us); checks every {} us (criterion below)\n",
                       st.scale_factor, st.scale_interval, -std::log(st.scale_factor) / st.scale_interval,
                       st.check_interval);
  }

  std::string criterion_report(const Case& c, const StageConfig& st, int platelets, int walls,
                               const std::vector<StageResult>& results) const override {
    return settle_criterion_report(c, st, platelets, walls, results);  // host/stages/fidelity.hpp
  }

  // The largest platelet kinetic energy while settling against the smallest barrier of the law.
  std::string run_fidelity(const Case& c, const RunProgress& p, const LawBarriers& barriers) const override {
    std::string o = "long-range barriers of the law (platelet level, idealised configurations):\n" + barriers.describe();
    const double ke = p.max_settle_ke;
    if (barriers.classes.empty()) {
      o += fmt::format("settling: largest platelet kinetic energy {:.3e} fJ; barrier scan off ([fidelity] barriers = false)\n",
                       ke);
    } else if (barriers.smallest < 0) {
      o += fmt::format("settling: largest platelet kinetic energy {:.3e} fJ; the law has no long-range barrier in any class, "
                       "so impact energy cannot carry platelets over one\n", ke);
    } else {
      const double eb = barriers.smallest_energy();
      const double ratio = ke / eb;
      o += fmt::format("settling: largest platelet kinetic energy {:.3e} fJ = {:.3g} x the smallest barrier ({} {:.3e} fJ); "
                       "threshold {}: {}\n", ke, ratio, barriers.classes[barriers.smallest].cls, eb,
                       c.fidelity.impact_barrier_ratio,
                       ratio > c.fidelity.impact_barrier_ratio ? "WARNING: impacts may cross barriers the real settling "
                                                                 "would not (lower gravity_factor / density_scale or add drag)"
                                                               : "ok");
    }
    return o;
  }

  bool run(StageContext& ctx, const StageConfig& st, int index) const override;

  // The criterion quantities against their thresholds, and an ETA from the exponential trend of both since
  // the last line (while both fall) plus the calm checks still needed.
  CheckLine check_line(StageContext& ctx, const StageConfig& st, const StepReport& r, double rate,
                       CheckTrend& trend) const override {
    const RunProgress& p = ctx.run_progress();
    PlateletState state;
    ctx.backend().download(state);
    const int nP = std::max(ctx.platelet_count(), 1);
    const double ke = r.kinetic_energy / nP, vmax = r.max_speed;
    const double dt = ctx.time_step().dt;
    const long long check_steps = std::max<long long>(1, std::llround(st.check_interval / (dt * st.dt_scale)));
    const double check_sim = check_steps * dt * st.dt_scale;
    const int checks_left = std::max(0, st.window - p.calm_checks);
    // Time (simulated us) for a quantity decaying exponentially from `prev` to `cur` over dt to reach `limit`.
    auto reach = [](double prev, double cur, double limit, double dt) {
      if (cur < limit) return 0.0;
      if (!(prev > cur) || !(cur > 0) || !(limit > 0) || !(dt > 0)) return -1.0;
      return std::log(cur / limit) / (std::log(prev / cur) / dt);
    };
    const double dt_trend = p.time - trend.time;
    const double t_ke = trend.time > 0 || trend.first > 0 ? reach(trend.first, ke, st.ke_per_platelet, dt_trend) : -1;
    const double t_v = trend.time > 0 || trend.second > 0 ? reach(trend.second, vmax, st.max_speed, dt_trend) : -1;
    CheckLine line;
    if (t_ke >= 0 && t_v >= 0 && rate > 0) {
      const double sim_left = std::max(t_ke, t_v) + checks_left * check_sim;
      line.eta = fmt::format("ETA ~{} (trend)", fmt_seconds(sim_left / rate * 3600));
    }
    trend.first = ke;
    trend.second = vmax;
    trend.time = p.time;
    line.text = fmt::format("[{}] step {} t {:.5g} us | KE/platelet {:.3e} fJ (< {:.1e}) | vmax {:.3e} um/us (< {:.1e}) | "
                            "calm {}/{} | unbal {:.3f} | e {:.3f}",
                            st.name, p.step, p.time, ke, st.ke_per_platelet, vmax, st.max_speed, p.calm_checks, st.window,
                            r.unbalanced_ratio(), ctx.void_ratio(ctx.sediment_height(state)));
    return line;
  }

  // complete_result: the default (the stage's wall time, the stress now, the sediment's void ratio).
  std::string met_wording() const override { return "settled"; }
};

bool SettleStage::run(StageContext& ctx, const StageConfig& st, int index) const {
  const Case& c = ctx.config();
  RunProgress& p = ctx.run_progress();
  Backend& backend = ctx.backend();
  const Dynamics dyn = ctx.dynamics(st);
  ctx.set_target(0);
  if (!p.stage_started) ctx.begin_stage(st, index);
  const long long check_steps = steps_for(st.check_interval, dyn.dt);
  const long long scale_steps = steps_for(st.scale_interval, dyn.dt);
  const long long max_steps = steps_for(st.max_time, dyn.dt);
  // Chunks also end every output.heartbeat_steps (fixed, so a resumed run takes the same chunks) for the heartbeat.
  const long long heartbeat_steps = c.output.heartbeat_steps > 0 ? c.output.heartbeat_steps : max_steps;
  const int nP = ctx.platelet_count();
  const double min_time = settle_min_time(c, st, nP);
  const bool need_support = support_required(c, st, static_cast<int>(backend.walls().size()));
  const PlateletTemplate& tmpl = ctx.tmpl();
  const LawBarriers& barriers = ctx.barriers();
  ctx.start_check_clock();
  StepReport r = backend.report();
  bool met = false;
  for (;;) {
    const long long done = p.step - p.stage_step0;
    if (done >= max_steps) break;
    const long long next = std::min({(done / check_steps + 1) * check_steps, (done / scale_steps + 1) * scale_steps, max_steps,
                                     (done / heartbeat_steps + 1) * heartbeat_steps});
    r = ctx.advance_guarded(static_cast<int>(next - done), st, dyn);
    p.step = p.stage_step0 + next;
    p.time = p.stage_time0 + next * dyn.dt;
    if (next % scale_steps == 0) backend.scale_velocities(st.scale_factor);
    if (next % check_steps != 0 && next != max_steps) {
      ctx.heartbeat(st);
      continue;
    }
    r = backend.report();  // after the velocity scaling
    ctx.guard_at_check(st, dyn, r);
    // Largest platelet kinetic energy (translation + rotation), for the fidelity report.
    PlateletState s;
    backend.download(s);
    {
      double kmax = 0;
      for (int i = 0; i < nP; ++i) kmax = std::max(kmax, kinetic_energy(s.vel[i], s.angmom[i], tmpl.mass, tmpl.inertia));
      if (kmax > p.max_settle_ke) {
        const double eb = barriers.smallest_energy();
        const double lim = c.fidelity.impact_barrier_ratio * eb;
        if (barriers.smallest >= 0 && kmax > lim && p.max_settle_ke <= lim && !ctx.quiet())
          std::cout << fmt::format("[{}] FIDELITY WARNING: a platelet carries {:.3e} fJ > {} x the smallest barrier ({} {:.3e} "
                                   "fJ): impacts may cross barriers (gravity_factor {}, density_scale {})\n",
                                   st.name, kmax, c.fidelity.impact_barrier_ratio, barriers.classes[barriers.smallest].cls,
                                   eb, c.speed.gravity_factor, c.speed.density_scale)
                    << std::flush;
        p.max_settle_ke = kmax;
      }
    }
    // Settled = slow, in mechanical equilibrium, supported, and after the fall (stages/settle_criterion.hpp).
    bool calm = r.kinetic_energy / std::max(nP, 1) < st.ke_per_platelet && r.max_speed < st.max_speed &&
                r.unbalanced_ratio() < st.unbalanced && p.time - p.stage_time0 >= min_time * (1 - 1e-12);
    if (calm && need_support) {
      AnalysisOptions ao;
      ao.cutoff = ctx.law().shape.cutoff;
      ao.threads = ctx.threads();
      calm = unsupported_platelets(analyze(tmpl, ao, s, backend.walls(), ctx.box())) == 0;
    }
    p.calm_checks = calm ? p.calm_checks + 1 : 0;
    if (p.calm_checks >= st.window) {
      met = true;
      break;
    }
    if (next == max_steps) break;
    CheckInfo criterion;
    criterion.ke_limit = st.ke_per_platelet;
    criterion.speed_limit = st.max_speed;
    criterion.calm_needed = st.window;
    if (!ctx.at_check(st, index, r, static_cast<double>(max_steps - next), criterion)) return false;
  }
  StageResult res;
  res.criterion_met = met;
  res.steps = p.step - p.stage_step0;
  res.sim_time = p.time - p.stage_time0;
  ctx.end_stage(st, index, res, r);
  ctx.write_snapshot(st.name);
  p.stage = index + 1;
  p.stage_started = false;
  ctx.refresh_lists();
  ctx.save_checkpoint("stage end", st.name);
  return true;
}

}  // namespace

const StageType& settle_stage_type() {
  static const SettleStage t;
  return t;
}

}  // namespace claydem
