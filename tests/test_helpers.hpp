// Shared fixtures for the claydem test suite: a law with every term switched on and every class distinct, the
// default template, dense random configurations, brute-force separations, temporary directories.
#pragma once
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "claydem/backend.hpp"
#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"
#include "reference_forces.hpp"
#include "scene.hpp"

namespace claydem::test {

// The law sections of a small test case (provisional strengths: FF near -10 nN at r0 = 0.002 um, B = 0).
inline const char* kSmallCaseLaw = R"([law.FF]
A = 0.45
ell = 0.0024
[law.EF]
A = 0.05
ell = 0.0024
[law.EE]
A = 0.05
ell = 0.0024
[law.FW]
A = 0.45
ell = 0.0024
[law.EW]
A = 0.05
ell = 0.0024
)";

// Every class has its own A, B (> 0, so the logistic term is exercised) and ell: a pair evaluated with the
// wrong class gives a visibly different force. Strengths are of the demo's order (FF near -10 nN per platelet).
// The message of the exception of type E that f() throws, or "(no error)" when it throws none.
template <class E, class F>
std::string thrown_message(F&& f) {
  try {
    f();
  } catch (const E& e) {
    return e.what();
  }
  return "(no error)";
}

inline LawTable test_law() {
  LawTable t;
  t.shape = LawShape{};
  const LawClassParams p[kNumLawClasses] = {
      {0.45, 0.020, 0.0024},   // FF
      {0.050, 0.0020, 0.0022}, // EF
      {0.060, 0.0030, 0.0026}, // EE
      {0.40, 0.015, 0.0025},   // FW
      {0.055, 0.0025, 0.0021}, // EW
  };
  for (int k = 0; k < kNumLawClasses; ++k) t.cls[k] = make_coeffs(p[k], t.shape);
  return t;
}

inline const PlateletTemplate& default_template() {
  static const PlateletTemplate t = make_hexagonal_platelet(TemplateParams{});
  return t;
}

inline Vec3 min_img(Vec3 d, const Box& box) {
  const Vec3 L = box.length();
  return {min_image(d.x, box.periodic[0], L.x), min_image(d.y, box.periodic[1], L.y),
          min_image(d.z, box.periodic[2], L.z)};
}

// Smallest surface separation between any sphere of a and any sphere of b (brute force, minimum image of
// the centres; valid for boxes longer than 2 x (platelet diameter + cutoff)). Returns +inf if the bounding
// spheres are further apart than 2 R + limit.
inline double min_surface_separation(const PlateletTemplate& t, Vec3 xa, Quat qa, Vec3 xb, Quat qb, const Box& box,
                                     double limit = 0.05) {
  const Vec3 dc = min_img(xb - xa, box);
  if (norm(dc) > 2 * t.bounding_radius + limit) return INFINITY;
  const Mat3 Ra = rotation_matrix(qa), Rb = rotation_matrix(qb);
  std::vector<Vec3> pb(t.count());
  for (int j = 0; j < t.count(); ++j) pb[j] = dc + Rb * t.offset[j];
  double best = INFINITY;
  for (int i = 0; i < t.count(); ++i) {
    const Vec3 pa = Ra * t.offset[i];
    // Spheres of a too far from b's bounding sphere cannot hold the minimum.
    if (norm(pa - dc) - t.radius[i] > t.bounding_radius + std::min(best, limit)) continue;
    for (int j = 0; j < t.count(); ++j) best = std::min(best, norm(pb[j] - pa) - t.radius[i] - t.radius[j]);
  }
  return best;
}

inline double min_separation_to_all(const PlateletTemplate& t, const PlateletState& s, const Box& box, Vec3 x, Quat q,
                                    int skip = -1) {
  double best = INFINITY;
  for (int p = 0; p < s.count(); ++p)
    if (p != skip) best = std::min(best, min_surface_separation(t, s.pos[p], s.quat[p], x, q, box));
  return best;
}

// Smallest sphere-sphere separation over all platelet pairs of a state.
inline double min_separation_of_state(const PlateletTemplate& t, const PlateletState& s, const Box& box) {
  double best = INFINITY;
  for (int p = 0; p < s.count(); ++p)
    for (int q = p + 1; q < s.count(); ++q)
      best = std::min(best, min_surface_separation(t, s.pos[p], s.quat[p], s.pos[q], s.quat[q], box));
  return best;
}

// Centre of platelet b (orientation qb) on the ray xa + d u, d in (0, 1.3], whose closest sphere pair with
// platelet a is `target` um away (bisection; the separation grows with d along the ray for convex shapes).
inline Vec3 place_at_separation(const PlateletTemplate& t, Vec3 xa, Quat qa, Quat qb, Vec3 u, double target,
                                const Box& box = Box{}) {
  u = (1.0 / norm(u)) * u;
  double lo = 0.0, hi = 1.3;
  for (int it = 0; it < 40; ++it) {
    const double mid = 0.5 * (lo + hi);
    (min_surface_separation(t, xa, qa, xa + mid * u, qb, box) < target ? lo : hi) = mid;
  }
  return xa + hi * u;
}

struct DenseOptions {
  int columns_x = 2, columns_y = 2;  // stack columns on a square grid
  int stack_height = 4;              // platelets per column
  int free_platelets = 6;            // random platelets pushed against the others
  double pitch = 1.004;              // um between column axes (edges of neighbouring stacks within reach)
  Vec3 origin{0, 0, 0};              // centre of the first column's lowest platelet
  double min_sep = 0.0006;           // um, no sphere pair closer (the law is steep below ~0.001)
  unsigned seed = 12345;
  Box box;                           // periodic box, if any (min image used throughout)
};

// A dense configuration: columns of near-parallel platelets (gaps 0.0015-0.006 um, tilts up to 4 mrad, offsets
// up to 0.04 um, random rotation about the normal) plus randomly oriented platelets brought from a random
// direction towards a random platelet until their closest sphere pair is 0.001-0.007 um away. Every platelet
// interacts with at least one other; no sphere pair is closer than min_sep.
inline PlateletState dense_configuration(const PlateletTemplate& t, const DenseOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  PlateletState s;
  const double th = t.thickness;
  for (int cx = 0; cx < o.columns_x; ++cx)
    for (int cy = 0; cy < o.columns_y; ++cy) {
      double z = o.origin.z;
      for (int k = 0; k < o.stack_height; ++k) {
        bool placed = false;
        for (int attempt = 0; attempt < 200 && !placed; ++attempt) {
          const double gap = 0.0015 + 0.0045 * uni(rng);
          const double zk = k == 0 ? z : z + th + gap;
          const double tilt = 0.004 * uni(rng), tilt_dir = 2 * M_PI * uni(rng);
          const Quat qt = quat_from_axis_angle({std::cos(tilt_dir), std::sin(tilt_dir), 0}, tilt);
          const Quat q = normalized(qt * quat_from_axis_angle({0, 0, 1}, 2 * M_PI * uni(rng)));
          const Vec3 x{o.origin.x + cx * o.pitch + 0.04 * (2 * uni(rng) - 1),
                       o.origin.y + cy * o.pitch + 0.04 * (2 * uni(rng) - 1), zk};
          if (min_separation_to_all(t, s, o.box, x, q) < o.min_sep) continue;
          s.add(x, q);
          z = zk;
          placed = true;
        }
        if (!placed) ADD_FAILURE() << "dense_configuration: could not place a stacked platelet";
      }
    }
  for (int f = 0; f < o.free_platelets; ++f) {
    bool placed = false;
    for (int attempt = 0; attempt < 200 && !placed; ++attempt) {
      const int target = static_cast<int>(uni(rng) * s.count());
      const double ct = 2 * uni(rng) - 1, ph = 2 * M_PI * uni(rng);
      const Vec3 u{std::sqrt(1 - ct * ct) * std::cos(ph), std::sqrt(1 - ct * ct) * std::sin(ph), ct};
      const Quat q = random_quaternion(uni(rng), uni(rng), uni(rng));
      const double want = 0.001 + 0.006 * uni(rng);
      double hi = 1.3, lo = 0.0;
      auto sep_at = [&](double d) { return min_separation_to_all(t, s, o.box, s.pos[target] + d * u, q); };
      if (sep_at(hi) < want) continue;
      for (int it = 0; it < 28; ++it) {
        const double mid = 0.5 * (lo + hi);
        (sep_at(mid) < want ? lo : hi) = mid;
      }
      const double got = sep_at(hi);
      if (got < o.min_sep || got > 0.008) continue;
      s.add(s.pos[target] + hi * u, q);
      placed = true;
    }
    if (!placed) ADD_FAILURE() << "dense_configuration: could not place a free platelet";
  }
  return s;
}

// Per platelet, the sum of the magnitudes of its sphere-pair (and sphere-wall) forces and of their torques about
// its centre: the scale of the round-off in its net force and torque, whatever the cancellation between terms.
struct LoadScale {
  std::vector<double> force, torque;
};
inline LoadScale load_scale(const PlateletTemplate& t, const LawTable& law, const PlateletState& s, const Box& box,
                            const std::vector<Wall>& walls) {
  const int nP = s.count(), nt = t.count();
  LoadScale out{std::vector<double>(nP, 0.0), std::vector<double>(nP, 0.0)};
  std::vector<std::vector<Vec3>> lever(nP, std::vector<Vec3>(nt));
  for (int p = 0; p < nP; ++p) {
    const Mat3 R = rotation_matrix(s.quat[p]);
    for (int i = 0; i < nt; ++i) lever[p][i] = R * t.offset[i];
  }
  const double cut = law.shape.cutoff;
  for (int p = 0; p < nP; ++p)
    for (int q = p + 1; q < nP; ++q) {
      const Vec3 dc = min_img(s.pos[p] - s.pos[q], box);
      if (norm(dc) > 2 * t.bounding_radius + cut) continue;
      for (int i = 0; i < nt; ++i) {
        const Vec3 ai = dc + lever[p][i];
        if (norm(ai) - t.radius[i] > t.bounding_radius + cut) continue;
        for (int j = 0; j < nt; ++j) {
          const Vec3 d = ai - lever[q][j];
          const double dist = norm(d), r = dist - t.radius[i] - t.radius[j];
          if (r >= cut) continue;
          const double f = std::fabs(law_force(law.cls[pair_class(t.kind[i], t.kind[j])], law.shape, r));
          out.force[p] += f;
          out.force[q] += f;
          out.torque[p] += f * norm(lever[p][i]);
          out.torque[q] += f * norm(lever[q][j]);
        }
      }
    }
  for (const auto& w : walls)
    for (int p = 0; p < nP; ++p)
      for (int i = 0; i < nt; ++i) {
        Vec3 dir;
        const double r = wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius, s.pos[p] + lever[p][i],
                                         t.radius[i], dir);
        if (r >= cut) continue;
        const double f = std::fabs(law_force(law.cls[wall_class(t.kind[i])], law.shape, r));
        out.force[p] += f;
        out.torque[p] += f * norm(lever[p][i]);
      }
  return out;
}

inline BackendSetup make_setup(const PlateletTemplate& t, const LawTable& law, const Box& box,
                               const std::vector<Wall>& walls, int threads, double skin = 0.005) {
  BackendSetup b;
  b.tmpl = t;
  b.law = law;
  b.box = box;
  b.walls = walls;
  b.neighbours.skin = skin;
  b.threads = threads;
  return b;
}

// Largest |v| over a list of vectors.
inline double max_norm(const std::vector<Vec3>& v) {
  double m = 0;
  for (const auto& x : v) m = std::max(m, norm(x));
  return m;
}

// World-frame angular momentum of one platelet about its own centre.
inline Vec3 world_spin(Quat q, Vec3 L_body) { return rotate(q, L_body); }

// A temporary directory removed at the end of the test.
struct TempDir {
  std::filesystem::path path;
  explicit TempDir(const std::string& tag) {
    static int counter = 0;
    path = std::filesystem::temp_directory_path() /
           ("claydem_test_" + tag + "_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::remove_all(path);
    std::filesystem::create_directories(path);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path, ec);
  }
  std::string file(const std::string& name) const { return (path / name).string(); }
};

inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
}

inline std::string read_text(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

}  // namespace claydem::test
