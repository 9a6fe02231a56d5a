#include "stages/fidelity.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

#include "reference_forces.hpp"
#include "stages/settle_criterion.hpp"

namespace claydem {

namespace {

struct Config {
  Quat qb;
  Vec3 axis;     // approach direction (b moves along +axis away from a)
  double reach;  // a's extent along axis + b's extent along -axis (surface to surface at gap 0)
};

Config config_for(const PlateletTemplate& t, const std::string& cls) {
  Config c;
  if (cls == "FF") {
    c.qb = quat_from_axis_angle({0, 0, 1}, 0.3217);
    c.axis = {0, 0, 1};
  } else if (cls == "EF") {
    // b edge-on: its body y axis (a flat edge faces -y) turned onto world z, so that edge faces a's face.
    c.qb = quat_from_axis_angle({1, 0, 0}, 0.5 * M_PI);
    c.axis = {0, 0, 1};
  } else {
    c.qb = {1, 0, 0, 0};
    c.axis = {0, 1, 0};  // corners at +-x, flat edges face +-y
  }
  double ea = -1e300, eb = -1e300;
  const Mat3 Rb = rotation_matrix(c.qb);
  for (int i = 0; i < t.count(); ++i) {
    ea = std::max(ea, dot(t.offset[i], c.axis) + t.radius[i]);
    eb = std::max(eb, -dot(Rb * t.offset[i], c.axis) + t.radius[i]);
  }
  c.reach = ea + eb;
  return c;
}

}  // namespace

double idealised_platelet_force(const PlateletTemplate& t, const LawTable& law, const std::string& cls, double g) {
  const Config c = config_for(t, cls);
  const PairProbe p = probe_pair(t, law, {0, 0, 0}, {1, 0, 0, 0}, (c.reach + g) * c.axis, c.qb);
  return dot(p.force_on_b, c.axis);
}

namespace {

// Mean idealised curve of one class at gap g. EE averages 4 line-ups of the two zig-zag rows (shifts along
// the edge by 0 and half the edge-sphere spacing, and b flipped over, which swaps its stagger), since the
// edge spheres are not jittered; FF and EF use one configuration (the face jitter makes FF smooth).
double mean_force(const PlateletTemplate& t, const LawTable& law, const Config& c, const std::string& cls, double g,
                  double edge_pitch) {
  if (cls != "EE") {
    const PairProbe p = probe_pair(t, law, {0, 0, 0}, {1, 0, 0, 0}, (c.reach + g) * c.axis, c.qb);
    return dot(p.force_on_b, c.axis);
  }
  double sum = 0;
  int n = 0;
  for (int flip = 0; flip < 2; ++flip)
    for (int k = 0; k < 4; k += 2) {
      const Quat q = flip ? quat_from_axis_angle({0, 1, 0}, M_PI) : Quat{1, 0, 0, 0};
      const Vec3 shift{0.25 * k * edge_pitch, 0, 0};
      const PairProbe p = probe_pair(t, law, {0, 0, 0}, {1, 0, 0, 0}, (c.reach + g) * c.axis + shift, q);
      sum += dot(p.force_on_b, c.axis);
      ++n;
    }
  return sum / n;
}

}  // namespace

LawBarriers law_barriers(const PlateletTemplate& t, const LawTable& law, int samples) {
  LawBarriers out;
  const double cut = law.shape.cutoff;
  const double g_hi = cut * 1.05, g_lo = 0.05 * cut;
  // Edge-sphere pitch along an edge (for the EE line-ups).
  double pitch = 0;
  {
    double best = 1e300;
    for (int i = 0; i < t.count(); ++i)
      for (int j = i + 1; j < t.count(); ++j)
        if (t.kind[i] == kEdge && t.kind[j] == kEdge)
          best = std::min(best, std::hypot(t.offset[i].x - t.offset[j].x, t.offset[i].y - t.offset[j].y));
    pitch = best < 1e300 ? best : 0.02;
  }
  for (const char* cls : {"FF", "EF", "EE"}) {
    ClassBarrier b;
    b.cls = cls;
    const Config c = config_for(t, cls);
    // Scan inwards until the close-range repulsion, then take the main (deepest) well g_A and the
    // repulsive hump outside it: barrier = integral of max(F, 0) from g_A out to the cutoff.
    std::vector<double> gs, fs;
    for (int i = 0; i <= samples; ++i) {
      const double g = g_hi - (g_hi - g_lo) * i / samples;
      const double f = mean_force(t, law, c, cls, g, pitch);
      gs.push_back(g);
      fs.push_back(f);
      if (f > 0 && i > 0 && *std::min_element(fs.begin(), fs.end()) < 0 && f > 10 * std::fabs(*std::min_element(fs.begin(), fs.end())))
        break;  // well inside the core
    }
    size_t iw = 0;
    for (size_t i = 0; i < fs.size(); ++i)
      if (fs[i] < fs[iw]) iw = i;
    b.well_force = std::min(0.0, fs[iw]);
    double hump = 0, peak = 0;
    for (size_t i = 1; i <= iw; ++i) {
      const double f0 = std::max(0.0, fs[i - 1]), f1 = std::max(0.0, fs[i]);
      hump += 0.5 * (f0 + f1) * (gs[i - 1] - gs[i]);
      peak = std::max(peak, fs[i]);
    }
    // Ignore round-off-sized humps.
    b.has_barrier = peak > 1e-6 * std::fabs(b.well_force) && peak > 0;
    b.peak_force = b.has_barrier ? peak : 0;
    b.energy = b.has_barrier ? hump : 0;
    out.classes.push_back(b);
  }
  for (size_t i = 0; i < out.classes.size(); ++i)
    if (out.classes[i].has_barrier && (out.smallest < 0 || out.classes[i].energy < out.classes[out.smallest].energy))
      out.smallest = static_cast<int>(i);
  return out;
}

std::string LawBarriers::describe() const {
  std::string s;
  for (const auto& c : classes) {
    if (c.has_barrier)
      s += fmt::format("  {}: barrier {:.3e} fJ (hump peak {:.4g} nN; well {:.4g} nN)\n", c.cls, c.energy, c.peak_force,
                       c.well_force);
    else
      s += fmt::format("  {}: no long-range barrier (no repulsive hump before the well; well {:.4g} nN)\n", c.cls,
                       c.well_force);
  }
  return s;
}

std::string settle_criterion_report(const Case& c, const StageConfig& st, int platelets, int walls,
                                    const std::vector<StageResult>& results) {
  std::string o;
  const double fall = derived_settle_min_time(c, st, platelets);
  const double used = settle_min_time(c, st, platelets);
  const double spacing = mean_platelet_spacing(c.scene, platelets);
  o += fmt::format("settle criterion of stage {}: KE/platelet < {:.3g} fJ, vmax < {:.3g} um/us, unbalanced < {:.3g}, {}, "
                   "for {} checks, after at least {:.4g} us ({})\n",
                   st.name, st.ke_per_platelet, st.max_speed, st.unbalanced,
                   support_required(c, st, walls) ? "every platelet supported (contact chain to a wall)"
                                                  : (st.supported ? "support not checked (no gravity or no walls)"
                                                                  : "support not checked (supported = false)"),
                   st.window, used,
                   st.min_time >= 0 ? fmt::format("min_time; the derived fall time is {:.4g} us", fall)
                   : fall > 0       ? fmt::format("a lone platelet's fall over the mean spacing {:.4g} um under g x {} "
                                                  "against drag {:.4g} /us", spacing, c.speed.gravity_factor,
                                                  settle_drag(st))
                                    : std::string("no fall: no gravity in this stage or no scene volume"));
  if (st.max_time < used)
    o += fmt::format("  ERROR: stage {}: max_time {} us is below its minimum time {:.4g} us, so it cannot settle\n",
                     st.name, st.max_time, used);
  for (const auto& r : results) {
    if (r.name != st.name) continue;
    if (r.criterion_met && fall > 0 && r.sim_time < fall)
      o += fmt::format("  ERROR: stage {} was reported settled after {:.4g} us, before the {:.4g} us a lone platelet "
                       "needs to fall the mean spacing: the criterion was met before the physics of settling happened "
                       "(min_time {} is below the fall time)\n",
                       st.name, r.sim_time, fall, st.min_time);
    else if (!r.criterion_met)
      o += fmt::format("  stage {}: NOT settled: stopped at max_time after {:.4g} us (e = {:.4g} is not a settled "
                       "void ratio)\n", st.name, r.sim_time, r.void_ratio);
    else
      o += fmt::format("  stage {}: settled after {:.4g} us (e = {:.4g})\n", st.name, r.sim_time, r.void_ratio);
  }
  return o;
}

bool inertial_number_exceeds(double inertial, double threshold) { return inertial > threshold * (1 + 1e-9); }

double inertial_number(double v, double h, double d, double rho, double sigma) {
  if (!(h > 0) || !(sigma > 0)) return 0;
  return std::fabs(v) / h * d * std::sqrt(rho / sigma);
}

}  // namespace claydem
