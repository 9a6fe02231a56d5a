// The settle stage: platelets fall and come to rest under gravity (or not), with periodic velocity scaling
// (the paper's drag) and optional damping, until the settle criterion (host/stages/settle_criterion.hpp) holds
// for `window` checks in a row or max_time passes. Its keys, its description and its loop.
#include <algorithm>
#include <cmath>
#include <iostream>

#include <fmt/format.h>

#include "analysis/analysis.hpp"
#include "simulation.hpp"
#include "stages/settle_criterion.hpp"
#include "stages/stage_types.hpp"
#include "stages/stage_util.hpp"

namespace claydem {

void read_settle_keys(const CaseReader& r, StageConfig& st) {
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

std::string settle_start_lines(const Case& case_, const StageConfig& st, const Dynamics& dyn, int walls, int platelets) {
  std::string out = fmt::format("[{}] settle: dt {:.3e} us, up to {} us; velocities x{} every {} us; settled when KE/platelet "
                                "< {:.1e} fJ, max speed < {:.1e} um/us, unbalanced < {}{} for {} checks of {} us, after "
                                "at least {:.4g} us ({})\n",
                                st.name, dyn.dt, st.max_time, st.scale_factor, st.scale_interval, st.ke_per_platelet,
                                st.max_speed, st.unbalanced,
                                support_required(case_, st, walls) ? " and every platelet supported (contact chain to a wall)"
                                                                   : "",
                                st.window, st.check_interval, settle_min_time(case_, st, platelets),
                                st.min_time >= 0 ? "min_time" : "fall time over the mean platelet spacing");
  if (st.max_time < settle_min_time(case_, st, platelets))
    out += fmt::format("[{}] WARNING: max_time {} us is below the minimum time: this stage cannot settle (the "
                       "fidelity report names it)\n", st.name, st.max_time);
  return out;
}

std::string settle_summary(const StageConfig& st) {
  return fmt::format(", velocity scaling {} every {} us (= drag {:.4g} 1/us); checks every {} us (criterion below)\n",
                     st.scale_factor, st.scale_interval, -std::log(st.scale_factor) / st.scale_interval, st.check_interval);
}

bool Simulation::run_settle(const StageConfig& st, int index) {
  const Dynamics dyn = dynamics(st);
  current_target_ = 0;
  if (!progress_.stage_started) begin_stage(st, index);
  const long long check_steps = steps_for(st.check_interval, dyn.dt);
  const long long scale_steps = steps_for(st.scale_interval, dyn.dt);
  const long long max_steps = steps_for(st.max_time, dyn.dt);
  // Chunks also end every output.heartbeat_steps (fixed, so a resumed run takes the same chunks) for the heartbeat.
  const long long heartbeat_steps = case_.output.heartbeat_steps > 0 ? case_.output.heartbeat_steps : max_steps;
  const int nP = scene_.state.count();
  const double min_time = settle_min_time(case_, st, nP);
  const bool need_support = support_required(case_, st, static_cast<int>(backend_->walls().size()));
  last_check_wall_ = wall_now();
  StepReport r = backend_->report();
  bool met = false;
  for (;;) {
    const long long done = progress_.step - progress_.stage_step0;
    if (done >= max_steps) break;
    const long long next = std::min({(done / check_steps + 1) * check_steps, (done / scale_steps + 1) * scale_steps, max_steps,
                                     (done / heartbeat_steps + 1) * heartbeat_steps});
    r = advance_guarded(static_cast<int>(next - done), st, dyn);
    progress_.step = progress_.stage_step0 + next;
    progress_.time = progress_.stage_time0 + next * dyn.dt;
    if (next % scale_steps == 0) backend_->scale_velocities(st.scale_factor);
    if (next % check_steps != 0 && next != max_steps) {
      heartbeat(st);
      continue;
    }
    r = backend_->report();  // after the velocity scaling
    guard_at_check(st, dyn, r);
    // Largest platelet kinetic energy (translation + rotation), for the fidelity report.
    PlateletState s;
    backend_->download(s);
    {
      double kmax = 0;
      for (int p = 0; p < nP; ++p) kmax = std::max(kmax, kinetic_energy(s.vel[p], s.angmom[p], tmpl_.mass, tmpl_.inertia));
      if (kmax > progress_.max_settle_ke) {
        const double eb = barriers_.smallest_energy();
        const double lim = case_.fidelity.impact_barrier_ratio * eb;
        if (barriers_.smallest >= 0 && kmax > lim && progress_.max_settle_ke <= lim && !opt_.quiet)
          std::cout << fmt::format("[{}] FIDELITY WARNING: a platelet carries {:.3e} fJ > {} x the smallest barrier ({} {:.3e} "
                                   "fJ): impacts may cross barriers (gravity_factor {}, density_scale {})\n",
                                   st.name, kmax, case_.fidelity.impact_barrier_ratio,
                                   barriers_.classes[barriers_.smallest].cls, eb, case_.speed.gravity_factor,
                                   case_.speed.density_scale)
                    << std::flush;
        progress_.max_settle_ke = kmax;
      }
    }
    // Settled = slow, in mechanical equilibrium, supported, and after the fall (stages/settle_criterion.hpp).
    bool calm = r.kinetic_energy / std::max(nP, 1) < st.ke_per_platelet && r.max_speed < st.max_speed &&
                r.unbalanced_ratio() < st.unbalanced && progress_.time - progress_.stage_time0 >= min_time * (1 - 1e-12);
    if (calm && need_support) {
      AnalysisOptions ao;
      ao.cutoff = law_.shape.cutoff;
      ao.threads = opt_.threads;
      calm = unsupported_platelets(analyze(tmpl_, ao, s, backend_->walls(), scene_.box)) == 0;
    }
    progress_.calm_checks = calm ? progress_.calm_checks + 1 : 0;
    if (progress_.calm_checks >= st.window) {
      met = true;
      break;
    }
    if (next == max_steps) break;
    if (!at_check(st, index, r, static_cast<double>(max_steps - next))) return false;
  }
  StageResult res;
  res.criterion_met = met;
  res.steps = progress_.step - progress_.stage_step0;
  res.sim_time = progress_.time - progress_.stage_time0;
  end_stage(st, index, res, r);
  write_snapshot(st.name);
  progress_.stage = index + 1;
  progress_.stage_started = false;
  refresh_lists();
  save_checkpoint("stage end", st.name);
  return true;
}

}  // namespace claydem
