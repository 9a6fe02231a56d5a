// The idealised configurations of design section 3 and the geometry-only pair sums on a separation grid.
//
// Separation s is always the gap between the outermost sphere surfaces along the contact normal in the
// unperturbed pose: FF the COM of the moving platelet to the mid-plane of the fixed one minus the thickness
// (design 3); EF the fixed platelet's face surface to the outermost surface of the edge-on platelet's edge
// spheres; EE the gap between the two rows of edge-sphere surfaces; FW/EW the wall to the outermost surface.
#include <algorithm>
#include <cmath>
#include <random>

#include "calibration/calibration.hpp"

namespace claydem::calib {

namespace {

Quat quat_from_matrix(const Mat3& R) {
  // Row-major R; Shepperd's method.
  const double* m = R.m;
  const double tr = m[0] + m[4] + m[8];
  Quat q;
  if (tr > 0) {
    const double S = std::sqrt(tr + 1.0) * 2;
    q = {0.25 * S, (m[7] - m[5]) / S, (m[2] - m[6]) / S, (m[3] - m[1]) / S};
  } else if (m[0] > m[4] && m[0] > m[8]) {
    const double S = std::sqrt(1.0 + m[0] - m[4] - m[8]) * 2;
    q = {(m[7] - m[5]) / S, 0.25 * S, (m[1] + m[3]) / S, (m[2] + m[6]) / S};
  } else if (m[4] > m[8]) {
    const double S = std::sqrt(1.0 + m[4] - m[0] - m[8]) * 2;
    q = {(m[2] - m[6]) / S, (m[1] + m[3]) / S, 0.25 * S, (m[5] + m[7]) / S};
  } else {
    const double S = std::sqrt(1.0 + m[8] - m[0] - m[4]) * 2;
    q = {(m[3] - m[1]) / S, (m[2] + m[6]) / S, (m[5] + m[7]) / S, 0.25 * S};
  }
  return normalized(q);
}

// Outward normal of edge e (between corners e and e+1 of the template's hexagon), body frame.
Vec3 edge_normal(int e) {
  const double a = (e + 0.5) * M_PI / 3.0;
  return {std::cos(a), std::sin(a), 0.0};
}

// Largest extent of the template along body-frame unit vector u: max(o.u + r).
double extent(const PlateletTemplate& t, Vec3 u) {
  double e = -1e300;
  for (int i = 0; i < t.count(); ++i) e = std::max(e, dot(t.offset[i], u) + t.radius[i]);
  return e;
}

// Edge-on orientation: body edge normal u_e -> world -z, body z -> world x, z x u_e -> world y.
Quat edge_down(int e) {
  const Vec3 u = edge_normal(e);
  const Vec3 z{0, 0, 1};
  const Vec3 v = cross(z, u);
  // World = R body; columns are the images of the body axes. R = W * Bt, with B = [u v z], W = [-z y x].
  const Vec3 W[3] = {{0, 0, -1}, {0, 1, 0}, {1, 0, 0}};
  const Vec3 Bc[3] = {u, v, z};
  Mat3 R{};
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      double sum = 0;
      for (int k = 0; k < 3; ++k) {
        const double w = r == 0 ? W[k].x : (r == 1 ? W[k].y : W[k].z);
        const double b = c == 0 ? Bc[k].x : (c == 1 ? Bc[k].y : Bc[k].z);
        sum += w * b;
      }
      R.m[r * 3 + c] = sum;
    }
  return quat_from_matrix(R);
}

Quat rot_z(double a) { return quat_from_axis_angle({0, 0, 1}, a); }
Quat rot_x(double a) { return quat_from_axis_angle({1, 0, 0}, a); }

// Spacing of consecutive edge spheres (the zig-zag period is twice it); 0.02 um if the template has none.
double edge_sphere_spacing(const PlateletTemplate& t) {
  int first = -1;
  for (int i = 0; i < t.count(); ++i)
    if (t.kind[i] == kEdge) {
      if (first < 0) {
        first = i;
        continue;
      }
      const Vec3 d = t.offset[i] - t.offset[first];  // variant 0: edge spheres are the same in all
      return std::sqrt(d.x * d.x + d.y * d.y);
    }
  return 0.02;
}

void build_pairs(const PlateletTemplate& t, const PlateletTemplate& tb, const LawShape& shape, ConfigSums& c,
                 Sample& smp) {
  const Vec3 n = c.normal;
  const double reach = 2 * (shape.cutoff + (c.s.back() + 1e-12)) + 2 * t.max_radius;
  const Mat3 Rb = rotation_matrix(smp.qb);
  std::vector<Vec3> xb(tb.count());
  double lo_b = 1e300;
  for (int j = 0; j < tb.count(); ++j) {
    xb[j] = smp.xb + Rb * tb.offsets(smp.variant_b)[j];
    lo_b = std::min(lo_b, dot(xb[j], n) - tb.radius[j]);
  }
  const double s0 = c.s.front(), s1 = c.s.back();
  if (c.wall) {
    for (int j = 0; j < tb.count(); ++j) {
      if (dot(xb[j], n) - tb.radius[j] > lo_b + reach) continue;
      const double h = dot(xb[j], n);  // wall at the origin, normal n
      if (h + s0 - tb.radius[j] >= shape.cutoff) continue;
      smp.pairs.push_back({Vec3{0, 0, h}, tb.radius[j], wall_class(tb.kind[j])});
    }
    return;
  }
  const Mat3 Ra = rotation_matrix(smp.qa);
  std::vector<Vec3> xa(t.count());
  double hi_a = -1e300;
  for (int i = 0; i < t.count(); ++i) {
    xa[i] = smp.xa + Ra * t.offsets(smp.variant_a)[i];
    hi_a = std::max(hi_a, dot(xa[i], n) + t.radius[i]);
  }
  std::vector<int> ia, jb;
  for (int i = 0; i < t.count(); ++i)
    if (dot(xa[i], n) + t.radius[i] >= hi_a - reach) ia.push_back(i);
  for (int j = 0; j < tb.count(); ++j)
    if (dot(xb[j], n) - tb.radius[j] <= lo_b + reach) jb.push_back(j);
  for (int i : ia)
    for (int j : jb) {
      const Vec3 d0 = xb[j] - xa[i];
      const double rs = t.radius[i] + tb.radius[j];
      // |d0 + s n| < cutoff + rs  <=>  s^2 + 2 p s + q < 0
      const double p = dot(d0, n);
      const double q = dot(d0, d0) - (shape.cutoff + rs) * (shape.cutoff + rs);
      const double disc = p * p - q;
      if (disc <= 0) continue;
      const double sa = -p - std::sqrt(disc), sb = -p + std::sqrt(disc);
      if (sb < s0 || sa > s1) continue;
      smp.pairs.push_back({d0, rs, pair_class(t.kind[i], tb.kind[j])});
    }
}

// Surface separation of a sampled sphere pair when the moving platelet is displaced by s along the normal,
// and the cosine between the pair axis and the normal (the share of the pair force on the normal).
double pair_separation(const ConfigSums& c, const PairGeom& pg, double s, double& cosn) {
  if (c.wall) {
    cosn = 1.0;
    return pg.d0.z + s - pg.rsum;
  }
  const Vec3 d = pg.d0 + s * c.normal;
  const double dist = norm(d);
  cosn = dot(d, c.normal) / dist;
  return dist - pg.rsum;
}

}  // namespace

ConfigSums compute_config_sums(const PlateletTemplate& t, const LawShape& shape, int config, const SampleOptions& opt,
                               const PlateletTemplate* moving) {
  const PlateletTemplate& tb = moving ? *moving : t;
  if (tb.count() != t.count()) throw CalibrationError("calibration: the two templates must have the same spheres");
  if (opt.s_lo <= 0 || opt.s_hi <= opt.s_lo || opt.ds <= 0)
    throw CalibrationError("calibration grid: need 0 < s_lo < s_hi and ds > 0");
  if (opt.samples[config] < 1) throw CalibrationError("calibration: at least one sample per configuration");
  ConfigSums c;
  c.config = config;
  c.wall = config == 3 || config == 4;
  c.normal = config == 2 ? Vec3{1, 0, 0} : Vec3{0, 0, 1};
  const int ns = static_cast<int>(std::floor((opt.s_hi - opt.s_lo) / opt.ds + 1e-9)) + 1;
  for (int i = 0; i < ns; ++i) c.s.push_back(opt.s_lo + i * opt.ds);

  std::mt19937_64 rng(opt.seed + 1000003ULL * static_cast<std::uint64_t>(config + 1));
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double top_a = extent(t, {0, 0, 1});  // face surface of a platelet lying flat
  const double period = 2 * edge_sphere_spacing(t);
  for (int j = 0; j < opt.samples[config]; ++j) {
    Sample smp;
    // Each body takes a random variant, independently, as two platelets of a run do (same variant with
    // probability 1/variants).
    smp.variant_a = std::min(t.variants - 1, static_cast<int>(uni(rng) * t.variants));
    smp.variant_b = std::min(tb.variants - 1, static_cast<int>(uni(rng) * tb.variants));
    smp.angle = 2 * M_PI * uni(rng);
    const double rad = opt.offset * std::sqrt(uni(rng)), ang = 2 * M_PI * uni(rng);
    const Vec3 disc{rad * std::cos(ang), rad * std::sin(ang), 0};
    switch (config) {
      case 0:  // FF: parallel, face over face
        smp.offset = disc;
        smp.qb = rot_z(smp.angle);
        smp.xb = {disc.x, disc.y, t.thickness};
        break;
      case 1: {  // EF: b edge-on, perpendicular, over the middle of a's face
        smp.offset = disc;
        smp.edge_b = static_cast<int>(uni(rng) * 6) % 6;
        smp.qb = rot_z(smp.angle) * edge_down(smp.edge_b);
        smp.xb = {disc.x, disc.y, top_a + extent(tb, edge_normal(smp.edge_b))};
        break;
      }
      case 2: {  // EE: coplanar, edges parallel, approaching along x
        smp.angle = 0;
        smp.edge_a = static_cast<int>(uni(rng) * 6) % 6;
        smp.edge_b = static_cast<int>(uni(rng) * 6) % 6;
        smp.flip = uni(rng) < 0.5 ? 1 : 0;
        smp.offset = {0, (uni(rng) - 0.5) * period, (2 * uni(rng) - 1) * opt.ee_offset_z};
        const double pa = (smp.edge_a + 0.5) * M_PI / 3.0, pb = (smp.edge_b + 0.5) * M_PI / 3.0;
        smp.qa = rot_z(-pa);
        smp.qb = rot_x(smp.flip ? M_PI : 0.0) * rot_z(M_PI - pb);
        smp.angle = smp.flip ? M_PI : 0.0;
        smp.xb = {extent(t, edge_normal(smp.edge_a)) + extent(tb, edge_normal(smp.edge_b)), smp.offset.y, smp.offset.z};
        break;
      }
      case 3:  // FW: flat over a wall
        smp.qb = rot_z(smp.angle);
        smp.xb = {0, 0, extent(tb, {0, 0, -1})};
        break;
      case 4:  // EW: edge-on against a wall
        smp.edge_b = static_cast<int>(uni(rng) * 6) % 6;
        smp.qb = rot_z(smp.angle) * edge_down(smp.edge_b);
        smp.xb = {0, 0, extent(tb, edge_normal(smp.edge_b))};
        break;
    }
    build_pairs(t, tb, shape, c, smp);
    c.samples.push_back(std::move(smp));
  }

  const int nsmp = c.nsamples();
  const int stride = kNumLawClasses * kTerms;
  c.per.assign(static_cast<size_t>(nsmp) * ns * stride, 0.0);
  const Vec3 n = c.normal;
#pragma omp parallel for schedule(dynamic)
  for (int j = 0; j < nsmp; ++j) {
    double* out = &c.per[static_cast<size_t>(j) * ns * stride];
    for (const PairGeom& pg : c.samples[j].pairs) {
      for (int i = 0; i < ns; ++i) {
        const double s = c.s[i];
        double cosn;
        const double r = pair_separation(c, pg, s, cosn);
        if (r >= shape.cutoff) {
          // Beyond the cutoff; all our configurations separate monotonically, so later s are too.
          if (c.wall || dot(pg.d0 + s * n, n) > 0) break;
          continue;
        }
        const double rho = clamp_separation(shape, r);
        double ia, ib;
        law_inverse_powers(shape, rho, ia, ib);
        const double lg = law_hump(shape, rho);
        double* o = out + (static_cast<size_t>(i) * kNumLawClasses + pg.cls) * kTerms;
        o[0] += cosn * ia;
        o[1] += cosn * ib;
        o[2] += cosn * lg;
      }
    }
  }
  c.mean.assign(static_cast<size_t>(ns) * stride, 0.0);
  for (int j = 0; j < nsmp; ++j)
    for (int q = 0; q < ns * stride; ++q) c.mean[q] += c.per[static_cast<size_t>(j) * ns * stride + q];
  for (double& v : c.mean) v /= nsmp;
  for (const Sample& smp : c.samples)
    for (const PairGeom& pg : smp.pairs) {
      double cosn;
      if (pair_separation(c, pg, c.s[0], cosn) < shape.cutoff) ++c.pairs_at_lo[pg.cls];
    }
  return c;
}

Sums compute_sums(const PlateletTemplate& t, const LawShape& shape, const SampleOptions& opt,
                  const PlateletTemplate* moving) {
  Sums s;
  s.options = opt;
  s.shape = shape;
  for (int k = 0; k < kNumLawClasses; ++k) s.cfg[k] = compute_config_sums(t, shape, k, opt, moving);
  return s;
}

double sample_force(const ConfigSums& c, int sample, const LawTable& law, double s) {
  double f = 0;
  for (const PairGeom& pg : c.samples[sample].pairs) {
    double cosn;
    const double r = pair_separation(c, pg, s, cosn);
    if (r >= law.shape.cutoff) continue;
    f += cosn * law_force(law.cls[pg.cls], law.shape, r);
  }
  return f;
}

double mean_force(const ConfigSums& c, const LawTable& law, double s) {
  double f = 0;
  for (int j = 0; j < c.nsamples(); ++j) f += sample_force(c, j, law, s);
  return f / c.nsamples();
}

}  // namespace claydem::calib
