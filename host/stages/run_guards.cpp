// The divergence guards as the run loops use them (the checks themselves: host/stages/guards.cpp). On a trip
// the run stops with DivergenceError: the message names the step, the platelets and the likely cause; the
// diverged poses go to RUN/diverged_poses.csv; no checkpoint of the bad state is written, so the last good
// one stays as it was.
#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "config_io.hpp"
#include "simulation.hpp"
#include "stages/stage_type.hpp"
#include "stages/stage_util.hpp"

namespace claydem {

GuardLimits Simulation::guard_limits(const Dynamics& dyn) const {
  GuardLimits g;
  g.dt = dyn.dt;
  g.cutoff = law_.shape.cutoff;
  g.r_min = law_.shape.r_min;
  g.max_step_displacement = step_displacement_limit(dt_.s0, law_.shape.cutoff);
  return g;
}

StepReport Simulation::advance_guarded(int n_steps, const StageConfig& st, const Dynamics& dyn) {
  if (loop_clock_.last_advance_end >= 0) {
    loop_clock_.gap_seconds += wall_now() - loop_clock_.last_advance_end;
    ++loop_clock_.gaps;
  }
  try {
    backend_->advance(n_steps, dyn);
  } catch (const std::exception& e) {
    // A backend that fails inside a batch (a neighbour grid sized from a runaway extent, say) has most
    // likely been fed a diverged state: if the state shows it, diagnose that; otherwise it is another error.
    PlateletState s;
    std::vector<GuardFinding> f;
    try {
      backend_->download(s);
      f = check_state(s, backend_->walls(), scene_.box, tmpl_, guard_limits(dyn));
    } catch (const std::exception&) {
    }
    if (f.empty()) throw;
    f.insert(f.begin(), {GuardKind::BackendFailure,
                         fmt::format("the backend failed within the {} steps after step {} ({})", n_steps, progress_.step,
                                     e.what()),
                         {}});
    progress_.step += n_steps;  // the message names the end of the failed batch
    progress_.time += n_steps * dyn.dt;
    diverge(st, dyn, std::move(f));
  }
  StepReport r = backend_->report();
  // Work done on the platelets by the moving platens over this batch (for the energy ledger).
  const auto walls = backend_->walls();
  for (size_t w = 0; w < walls.size() && w < r.wall_normal_mean.size(); ++w)
    if (walls[w].speed != 0) energy_.wall_work += r.wall_normal_mean[w] * walls[w].speed * n_steps * dyn.dt;
  auto f = check_report(r, guard_limits(dyn));
  if (!f.empty()) {
    progress_.step += n_steps;
    progress_.time += n_steps * dyn.dt;
    diverge(st, dyn, std::move(f));
  }
  loop_clock_.last_advance_end = wall_now();
  return r;
}

void Simulation::guard_at_check(const StageConfig& st, const Dynamics& dyn, const StepReport& r) {
  PlateletState s;
  backend_->download(s);
  auto f = check_state(s, backend_->walls(), scene_.box, tmpl_, guard_limits(dyn));
  // Energy: skipped when gravity acts along a periodic axis (the wrap would jump the gravity potential).
  bool gravity_periodic = false;
  for (int a = 0; a < 3; ++a) gravity_periodic = gravity_periodic || (scene_.box.periodic[a] && (&dyn.gravity.x)[a] != 0);
  if (f.empty() && !gravity_periodic) {
    const double pe = backend_->potential_energy();
    const double ug = gravity_potential(s, tmpl_.mass, dyn.gravity);
    std::string what;
    if (energy_grew_without_work(energy_, r.kinetic_energy, pe, ug, s.count(), &what))
      f.push_back({GuardKind::Energy, what, {}});
    energy_.have = true;
    energy_.kinetic = r.kinetic_energy;
    energy_.potential = pe;
    energy_.energy = r.kinetic_energy + pe + ug;
    energy_.wall_work = 0;
  }
  if (!f.empty()) diverge(st, dyn, std::move(f));
}

void Simulation::diverge(const StageConfig& st, const Dynamics& dyn, std::vector<GuardFinding> findings) {
  PlateletState s;
  bool have_state = true;
  try {
    backend_->download(s);
  } catch (const std::exception&) {
    have_state = false;
  }
  // Name the platelets: the report says only that something happened, the state says to whom.
  std::vector<int> ids;
  bool clamped = false, range = false, motion = false;
  for (const auto& f : findings) {
    ids.insert(ids.end(), f.ids.begin(), f.ids.end());
    clamped = clamped || f.kind == GuardKind::Clamped;
    range = range || f.kind == GuardKind::SumRange;
    motion = motion || f.kind == GuardKind::Speed || f.kind == GuardKind::Spin || f.kind == GuardKind::NonFinite ||
             f.kind == GuardKind::Energy || f.kind == GuardKind::Outside || f.kind == GuardKind::BackendFailure;
  }
  if (have_state && ids.empty()) {
    for (auto& f : check_state(s, backend_->walls(), scene_.box, tmpl_, guard_limits(dyn))) {
      ids.insert(ids.end(), f.ids.begin(), f.ids.end());
      // The state's finding names the platelets: it replaces the report's of the same kind.
      auto same = std::find_if(findings.begin(), findings.end(),
                               [&](const GuardFinding& g) { return g.kind == f.kind && g.ids.empty(); });
      if (same != findings.end()) *same = std::move(f);
      else findings.push_back(std::move(f));
    }
  }
  std::string pairs;
  if (have_state && (clamped || range)) {
    for (const auto& pr : platelet_pairs_closer_than(tmpl_, s, scene_.box, law_.shape.r_min)) {
      pairs += fmt::format("{}{}-{}", pairs.empty() ? "" : ", ", pr.first, pr.second);
      ids.push_back(pr.first);
      ids.push_back(pr.second);
    }
  }
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());

  std::string msg = fmt::format("[{}] step {} (t {:.6g} us): the run diverged or is about to:\n", st.name, progress_.step, progress_.time);
  for (const auto& f : findings) msg += "  - " + f.what + "\n";
  if (!pairs.empty()) msg += "  - overlapping platelet pairs (gap below r_min): " + pairs + "\n";
  if (!ids.empty()) {
    std::string list;
    for (size_t i = 0; i < ids.size() && i < 12; ++i) list += (i ? ", " : "") + std::to_string(ids[i]);
    if (ids.size() > 12) list += fmt::format(" and {} more", ids.size() - 12);
    msg += "  platelets (stable ids): " + list + "\n";
  } else {
    msg += "  platelets: the backend did not say which\n";
  }
  // The likely cause, from how the step compares with the stiffest contact's critical step.
  const StageType& type = stage_type(st.type);
  const double ratio = dt_.critical > 0 ? dyn.dt / dt_.critical : 0;
  const std::string step_cause = fmt::format(
      "time step too large: the step {:.3e} us (time.dt {:.3e} x dt_scale {}) is {:.3g} x the critical step {:.3e} us "
      "of a platelet on {} FF contacts (k_FF {:.3e} nN/um); lower time.dt or time.factor, or the stage's dt_scale",
      dyn.dt, dt_.dt, st.dt_scale, ratio, dt_.critical, case_.time.contacts, dt_.stiffness);
  const std::string speed_cause = fmt::format(
      "a speed option: density_scale {}, gravity_factor {}{} drive platelets faster than the step resolves",
      case_.speed.density_scale, case_.speed.gravity_factor, type.divergence_options(st));
  const std::string law_cause =
      "the law: its short-range repulsion did not keep the platelets apart at this load (the force is clamped below "
      "r_min), or, in fixed-point mode, the forces exceed the accumulator range (use the double reduction)";
  // Under load the contacts are pressed below the FF equilibrium and stiffen: the critical step shrinks with
  // the target while the estimate above is taken at 0.75 s0.
  const std::string load_cause = fmt::format(
      "time step too large for this load: at the target {:.4g} kPa the contacts are pressed far below the FF "
      "equilibrium and are stiffer than the {:.3e} nN/um the critical step {:.3e} us was estimated with; lower the "
      "stage's dt_scale or time.dt (the step is {:.3e} us)",
      current_target_, dt_.stiffness, dt_.critical, dyn.dt);
  std::vector<std::string> causes;
  if (ratio > 1) causes = {step_cause, speed_cause, law_cause};
  else if (type.under_load() && !((clamped || range) && !motion)) causes = {load_cause, speed_cause, law_cause};
  else if ((clamped || range) && !motion) causes = {law_cause, step_cause, speed_cause};
  else causes = {speed_cause, step_cause, law_cause};
  msg += "  likely cause: " + causes[0] + "\n  otherwise: " + causes[1] + "\n  or: " + causes[2] + "\n";

  if (opt_.write_outputs) {
    try {
      if (series_) series_->flush_h5();
      if (have_state) write_poses_csv(out_dir_ + "/diverged_poses.csv", s, scene_.box.any_periodic() ? &scene_.box : nullptr);
      msg += fmt::format("  the diverged poses are in {}/diverged_poses.csv; ", out_dir_);
    } catch (const std::exception& e) {
      msg += std::string("  (could not write the diverged poses: ") + e.what() + "); ";
    }
    msg += last_checkpoint_step_ >= 0
               ? fmt::format("no checkpoint of this state was written: {}/checkpoint.bin (step {}) is the last good one",
                             out_dir_, last_checkpoint_step_)
               : std::string("no checkpoint had been written yet, none was written now");
  }
  throw DivergenceError(msg, progress_.step, ids);
}

}  // namespace claydem
