#include "stages/settle_criterion.hpp"

#include <cmath>
#include <limits>

#include "analysis/analysis.hpp"
#include "scene.hpp"

namespace claydem {

double settle_drag(const StageConfig& st) {
  const double scaling = st.scale_factor > 0 && st.scale_factor < 1 && st.scale_interval > 0
                             ? -std::log(st.scale_factor) / st.scale_interval
                             : 0.0;
  return scaling + st.viscous_damping;
}

double fall_time(double distance, double g, double c) {
  if (!(distance > 0)) return 0;
  if (!(g > 0)) return std::numeric_limits<double>::infinity();
  auto z = [&](double t) {
    const double ct = c * t;
    if (ct < 1e-4) return 0.5 * g * t * t * (1 - ct / 3);  // series: no cancellation
    return g / c * (t + std::expm1(-ct) / c);
  };
  double lo = 0, hi = std::sqrt(2 * distance / g);  // free fall: a lower bound with drag
  while (z(hi) < distance) hi *= 2;
  for (int i = 0; i < 200 && hi - lo > 1e-12 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (z(mid) < distance ? lo : hi) = mid;
  }
  return hi;
}

double mean_platelet_spacing(const SceneConfig& s, int platelets) {
  const double v = scene_volume(s);
  if (!(v > 0) || platelets <= 0) return 0;
  return std::cbrt(v / platelets);
}

double derived_settle_min_time(const Case& c, const StageConfig& st, int platelets) {
  const double g = st.gravity ? c.gravity * c.speed.gravity_factor * (1 - st.local_damping) : 0.0;
  const double d = mean_platelet_spacing(c.scene, platelets);
  if (!(g > 0) || !(d > 0)) return 0;
  return fall_time(d, g, settle_drag(st));
}

double settle_min_time(const Case& c, const StageConfig& st, int platelets) {
  return st.min_time >= 0 ? st.min_time : derived_settle_min_time(c, st, platelets);
}

bool support_required(const Case& c, const StageConfig& st, int walls) {
  return st.supported && st.gravity && c.gravity * c.speed.gravity_factor > 0 && walls > 0;
}

int unsupported_platelets(int n, const std::vector<std::pair<int, int>>& contacts, const std::vector<bool>& touches_wall) {
  std::vector<std::vector<int>> adj(n);
  for (const auto& [a, b] : contacts) {
    adj[a].push_back(b);
    adj[b].push_back(a);
  }
  std::vector<bool> seen(n, false);
  std::vector<int> todo;
  for (int p = 0; p < n; ++p)
    if (touches_wall[p]) {
      seen[p] = true;
      todo.push_back(p);
    }
  while (!todo.empty()) {
    const int p = todo.back();
    todo.pop_back();
    for (int q : adj[p])
      if (!seen[q]) {
        seen[q] = true;
        todo.push_back(q);
      }
  }
  int unsupported = 0;
  for (int p = 0; p < n; ++p) unsupported += seen[p] ? 0 : 1;
  return unsupported;
}

int unsupported_platelets(const AnalysisResult& a) {
  std::vector<std::pair<int, int>> edges;
  edges.reserve(a.contacts.size());
  for (const auto& k : a.contacts) edges.emplace_back(k.a, k.b);
  std::vector<bool> wall(a.platelets, false);
  for (const auto& w : a.wall_contacts) wall[w.platelet] = true;
  return unsupported_platelets(a.platelets, edges, wall);
}

}  // namespace claydem
