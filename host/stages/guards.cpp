#include "stages/guards.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "claydem/rigid_body.hpp"

namespace claydem {

namespace {

bool finite(Vec3 v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
bool finite(Quat q) { return std::isfinite(q.w) && std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z); }

std::string id_list(const std::vector<int>& ids, size_t max_shown = 8) {
  std::string s;
  for (size_t i = 0; i < ids.size() && i < max_shown; ++i) s += (i ? ", " : "") + std::to_string(ids[i]);
  if (ids.size() > max_shown) s += fmt::format(" and {} more", ids.size() - max_shown);
  return s;
}

}  // namespace

double step_displacement_limit(double s0_ff, double cutoff) { return s0_ff > 0 ? 0.5 * s0_ff : 0.1 * cutoff; }

std::vector<GuardFinding> check_report(const StepReport& r, const GuardLimits& lim) {
  std::vector<GuardFinding> f;
  if (r.nonfinite || !std::isfinite(r.kinetic_energy) || !std::isfinite(r.max_speed) ||
      !std::isfinite(r.sum_contact_force) || !std::isfinite(r.sum_net_force))
    f.push_back({GuardKind::NonFinite,
                 fmt::format("a non-finite value (kinetic energy {}, max speed {}, backend flag {})", r.kinetic_energy,
                             r.max_speed, r.nonfinite ? "set" : "clear"),
                 {}});
  if (r.clamped_pairs > 0)
    f.push_back({GuardKind::Clamped,
                 fmt::format("{} sphere pair evaluations at a gap below law r_min = {} um (platelets overlap; the force "
                             "there is clamped, largest per-platelet contact sum {:.4g} nN)",
                             r.clamped_pairs, lim.r_min, r.max_contact_sum),
                 {}});
  if (r.sum_out_of_range)
    f.push_back({GuardKind::SumRange,
                 fmt::format("a per-platelet or per-wall force sum left the backend's accumulator range (largest "
                             "per-platelet contact sum {:.4g} nN)", r.max_contact_sum),
                 {}});
  if (std::isfinite(r.max_speed) && r.max_speed * lim.dt > lim.max_step_displacement)
    f.push_back({GuardKind::Speed,
                 fmt::format("the fastest platelet moves {:.3e} um per step ({:.3e} um/us x dt {:.3e} us), more than the "
                             "bound {:.3e} um", r.max_speed * lim.dt, r.max_speed, lim.dt, lim.max_step_displacement),
                 {}});
  return f;
}

std::vector<GuardFinding> check_state(const PlateletState& s, const std::vector<Wall>& walls, const Box& box,
                                      const PlateletTemplate& t, const GuardLimits& lim) {
  std::vector<GuardFinding> f;
  std::vector<int> nonfinite, fast, spin, outside;
  double worst_move = 0, worst_spin = 0, worst_out = 0;
  std::string out_wall;
  for (int p = 0; p < s.count(); ++p) {
    if (!finite(s.pos[p]) || !finite(s.quat[p]) || !finite(s.vel[p]) || !finite(s.angmom[p])) {
      nonfinite.push_back(s.id[p]);
      continue;
    }
    const double move = norm(s.vel[p]) * lim.dt;
    if (move > lim.max_step_displacement) fast.push_back(s.id[p]);
    worst_move = std::max(worst_move, move);
    const double rim = norm(body_omega(s.angmom[p], t.inertia)) * t.bounding_radius * lim.dt;
    if (rim > lim.max_step_displacement) spin.push_back(s.id[p]);
    worst_spin = std::max(worst_spin, rim);
    for (const auto& w : walls) {
      // Along a periodic axis a plane does not bound anything the guard could judge; the cylinder is along z.
      if (w.type == WallType::Plane) {
        bool periodic_normal = false;
        for (int a = 0; a < 3; ++a) periodic_normal = periodic_normal || (box.periodic[a] && (&w.normal.x)[a] != 0);
        if (periodic_normal) continue;
      }
      Vec3 dir;
      const double sep = wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, s.pos[p], 0.0, dir);
      if (sep < -lim.cutoff) {
        outside.push_back(s.id[p]);
        if (-sep > worst_out) {
          worst_out = -sep;
          out_wall = w.name;
        }
        break;
      }
    }
  }
  if (!nonfinite.empty())
    f.push_back({GuardKind::NonFinite,
                 fmt::format("non-finite position, orientation or velocity of platelet(s) {}", id_list(nonfinite)), nonfinite});
  if (!fast.empty())
    f.push_back({GuardKind::Speed,
                 fmt::format("platelet(s) {} move up to {:.3e} um per step, more than the bound {:.3e} um", id_list(fast),
                             worst_move, lim.max_step_displacement),
                 fast});
  if (!spin.empty())
    f.push_back({GuardKind::Spin,
                 fmt::format("platelet(s) {} spin so fast that the rim moves up to {:.3e} um per step, more than the bound "
                             "{:.3e} um", id_list(spin), worst_spin, lim.max_step_displacement),
                 spin});
  if (!outside.empty())
    f.push_back({GuardKind::Outside,
                 fmt::format("platelet(s) {} have left the container (centre up to {:.4g} um beyond the wall '{}')",
                             id_list(outside), worst_out, out_wall),
                 outside});
  return f;
}

std::vector<std::pair<int, int>> platelet_pairs_closer_than(const PlateletTemplate& t, const PlateletState& s,
                                                            const Box& box, double gap, int max_pairs) {
  std::vector<std::pair<int, int>> out;
  const Vec3 L = box.length();
  const int n = t.count();
  for (int a = 0; a < s.count() && static_cast<int>(out.size()) < max_pairs; ++a) {
    if (!finite(s.pos[a]) || !finite(s.quat[a])) continue;
    const Mat3 Ra = rotation_matrix(s.quat[a]);
    const Vec3* oa = t.offsets(template_variant(s.id[a], t.variants));
    for (int b = a + 1; b < s.count() && static_cast<int>(out.size()) < max_pairs; ++b) {
      if (!finite(s.pos[b]) || !finite(s.quat[b])) continue;
      Vec3 d = s.pos[b] - s.pos[a];
      d = {min_image(d.x, box.periodic[0], L.x), min_image(d.y, box.periodic[1], L.y), min_image(d.z, box.periodic[2], L.z)};
      if (norm(d) > 2 * t.bounding_radius + gap) continue;
      const Mat3 Rb = rotation_matrix(s.quat[b]);
      const Vec3* ob = t.offsets(template_variant(s.id[b], t.variants));
      bool close = false;
      for (int i = 0; i < n && !close; ++i) {
        const Vec3 pa = Ra * oa[i];
        for (int j = 0; j < n; ++j)
          if (norm(d + Rb * ob[j] - pa) - t.radius[i] - t.radius[j] < gap) {
            close = true;
            break;
          }
      }
      if (close) out.push_back({s.id[a], s.id[b]});
    }
  }
  return out;
}

double gravity_potential(const PlateletState& s, double mass, Vec3 gravity) {
  double u = 0;
  for (int p = 0; p < s.count(); ++p) u -= mass * dot(gravity, s.pos[p]);
  return u;
}

bool energy_grew_without_work(const EnergyLedger& prev, double kinetic_now, double potential_now, double gravity_now,
                              int platelets, std::string* what) {
  if (!prev.have) return false;
  const double e_now = kinetic_now + potential_now + gravity_now;
  const double growth = e_now - prev.energy - prev.wall_work;
  const double tol = 0.2 * (std::fabs(prev.potential) + prev.kinetic + std::fabs(prev.wall_work)) + 1e-4 * platelets;
  if (std::isfinite(e_now) && growth <= tol) return false;
  if (what)
    *what = fmt::format("the mechanical energy grew by {:.4g} fJ since the last check (kinetic {:.4g} -> {:.4g} fJ, "
                        "interaction {:.4g} -> {:.4g} fJ) while the walls did {:.4g} fJ of work; allowed {:.4g} fJ",
                        e_now - prev.energy, prev.kinetic, kinetic_now, prev.potential, potential_now, prev.wall_work, tol);
  return true;
}

}  // namespace claydem
