// Contact detection and classification, stacks and the stack-size fit. See analysis.hpp.
//
// Execution: a platelet-level cell grid (cells >= 2 bounding radii + cutoff) gives candidate platelet pairs
// whose bounding spheres come within the cutoff; each candidate is then examined in the frame of platelet a:
// b's spheres are transformed once (R_a^T R_b o + R_a^T d), those outside a's slab |z| <= t/2 + cutoff or
// outside its in-plane disc are rejected at once, and the rest look up a's spheres in a 2D grid over the
// template. Candidate pairs are distributed over OpenMP threads (dynamic schedule); every thread keeps its own
// contact list and the lists are merged and sorted, so the result does not depend on the thread count.
#include "analysis/analysis.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cmath>
#include <numeric>

#include <omp.h>

namespace claydem {

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

// In-plane grid over the spheres of one template variant (body frame), so that a query sphere finds its
// neighbours among ~9 cells instead of all 781 spheres.
struct TemplateGrid {
  double lo = 0, h = 1;
  int n = 1;
  const Vec3* offset = nullptr;   // the variant's offsets
  std::vector<int> start, index;  // CSR: spheres of cell c are index[start[c] .. start[c+1])
  double z_extent = 0, r_extent = 0, max_radius = 0;

  TemplateGrid(const PlateletTemplate& t, int variant, double cutoff) : offset(t.offsets(variant)) {
    for (int k = 0; k < t.count(); ++k) {
      const Vec3 o = offset[k];
      z_extent = std::max(z_extent, std::fabs(o.z) + t.radius[k]);
      r_extent = std::max(r_extent, std::hypot(o.x, o.y) + t.radius[k]);
      max_radius = std::max(max_radius, t.radius[k]);
    }
    h = 2 * max_radius + cutoff;  // a query reaches at most r_k + max_radius + cutoff <= h: 3 x 3 cells
    lo = -r_extent;
    n = std::max(1, static_cast<int>(std::ceil(2 * r_extent / h)));
    std::vector<int> cell(t.count()), count(n * n + 1, 0);
    for (int k = 0; k < t.count(); ++k) {
      cell[k] = cell_of(offset[k].x, offset[k].y);
      ++count[cell[k] + 1];
    }
    start.assign(n * n + 1, 0);
    for (int c = 0; c < n * n; ++c) start[c + 1] = start[c] + count[c + 1];
    index.resize(t.count());
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (int k = 0; k < t.count(); ++k) index[fill[cell[k]]++] = k;
  }
  int clampi(int v) const { return v < 0 ? 0 : (v >= n ? n - 1 : v); }
  int cell_of(double x, double y) const {
    return clampi(static_cast<int>(std::floor((y - lo) / h))) * n + clampi(static_cast<int>(std::floor((x - lo) / h)));
  }
};

// One grid per template variant.
struct PairScratch {
  const PlateletTemplate* t;
  std::vector<TemplateGrid> grids;
  double cutoff;
  PairScratch(const PlateletTemplate& tm, double cut) : t(&tm), cutoff(cut) {
    for (int v = 0; v < tm.variants; ++v) grids.emplace_back(tm, v, cut);
  }
};

// a and b use template variants va and vb.
bool pair_contact_grid(const PairScratch& ps, Vec3 d, Quat qa, Quat qb, int va, int vb, PlateletContact& out) {
  const PlateletTemplate& t = *ps.t;
  const TemplateGrid& g = ps.grids[va];
  const Vec3* off_b = t.offsets(vb);
  const double cut = ps.cutoff;
  const Mat3 ra = rotation_matrix(qa), rb = rotation_matrix(qb);
  // R = Ra^T Rb (b's body frame to a's body frame), dl = Ra^T d.
  Mat3 r;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j)
      r.m[3 * i + j] = ra.m[i] * rb.m[j] + ra.m[3 + i] * rb.m[3 + j] + ra.m[6 + i] * rb.m[6 + j];
  const Vec3 dl = transpose_mul(ra, d);
  int ff = 0, ee = 0, ea = 0, eb = 0;
  double min_gap = 1e300;
  const double zlim = g.z_extent + cut, rlim = g.r_extent + cut;
  for (int k = 0; k < t.count(); ++k) {
    const Vec3 p = r * off_b[k] + dl;
    const double rk = t.radius[k];
    if (std::fabs(p.z) - rk > zlim) continue;
    const double rho2 = p.x * p.x + p.y * p.y, rl = rlim + rk;
    if (rho2 > rl * rl) continue;
    const int cx = static_cast<int>(std::floor((p.x - g.lo) / g.h)), cy = static_cast<int>(std::floor((p.y - g.lo) / g.h));
    const int kb = t.kind[k];
    for (int y = std::max(0, cy - 1); y <= std::min(g.n - 1, cy + 1); ++y)
      for (int x = std::max(0, cx - 1); x <= std::min(g.n - 1, cx + 1); ++x) {
        const int c = y * g.n + x;
        for (int s = g.start[c]; s < g.start[c + 1]; ++s) {
          const int j = g.index[s];
          const Vec3 q = p - g.offset[j];
          const double reach = cut + rk + t.radius[j];
          const double d2 = dot(q, q);
          if (d2 >= reach * reach) continue;
          const double gap = std::sqrt(d2) - rk - t.radius[j];
          min_gap = std::min(min_gap, gap);
          const int ka = t.kind[j];
          if (ka == kFace && kb == kFace) ++ff;
          else if (ka == kEdge && kb == kEdge) ++ee;
          else if (ka == kEdge) ++ea;
          else ++eb;
        }
      }
  }
  const int pairs = ff + ee + ea + eb;
  if (pairs == 0) return false;
  out.pairs = pairs;
  out.ff = ff;
  out.ee = ee;
  out.edge_a = ea;
  out.edge_b = eb;
  out.min_gap = min_gap;
  const double c = std::fabs(dot(body_normal(qa), body_normal(qb)));
  out.angle_deg = std::acos(std::min(1.0, c)) * kRadToDeg;
  return true;
}

void finish_contact(PlateletContact& c, const AnalysisOptions& o, Vec3 d, Quat qa, Quat qb, double thickness) {
  c.cls = classify_contact(c, o.parallel_tolerance_deg);
  if (c.cls == kContactFF) {
    c.ff_separation = ff_separation(d, qa, qb, thickness, o.ff_separation);
    c.cohesive = c.ff_separation <= o.cohesive_separation;
  }
}

double template_thickness(const PlateletTemplate& t) {
  if (t.thickness > 0) return t.thickness;
  double z = 0;
  for (int k = 0; k < t.count(); ++k) z = std::max(z, std::fabs(t.offset[k].z) + t.radius[k]);
  return 2 * z;
}

double template_bounding_radius(const PlateletTemplate& t) {
  if (t.bounding_radius > 0) return t.bounding_radius;
  double r = 0;
  for (int k = 0; k < t.count(); ++k) r = std::max(r, norm(t.offset[k]) + t.radius[k]);
  return r;
}

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[std::max(a, b)] = std::min(a, b);  // root = smallest node
  }
};

// Candidate platelet pairs whose bounding spheres come within `reach` (centre distance), via a cell grid.
std::vector<std::pair<int, int>> candidate_pairs(const PlateletState& s, const Box& box, double reach) {
  const int n = s.count();
  std::vector<std::pair<int, int>> out;
  if (n < 2) return out;
  double lo[3], len[3];
  int nc[3];
  bool per[3];
  const Vec3 blo = box.lo, bhi = box.hi;
  const double bl[3] = {blo.x, blo.y, blo.z}, bh[3] = {bhi.x, bhi.y, bhi.z};
  for (int a = 0; a < 3; ++a) {
    per[a] = box.periodic[a] && bh[a] > bl[a];
    if (per[a]) {
      lo[a] = bl[a];
      len[a] = bh[a] - bl[a];
    } else {
      double mn = 1e300, mx = -1e300;
      for (int i = 0; i < n; ++i) {
        const double v = a == 0 ? s.pos[i].x : (a == 1 ? s.pos[i].y : s.pos[i].z);
        mn = std::min(mn, v);
        mx = std::max(mx, v);
      }
      lo[a] = mn;
      len[a] = std::max(mx - mn, 1e-9);
    }
    nc[a] = std::max(1, static_cast<int>(std::floor(len[a] / reach)));
    if (!per[a]) nc[a] = std::min(nc[a], 1 << 10);
    if (per[a] && nc[a] < 3) nc[a] = 1;  // every platelet is a neighbour along this axis
  }
  auto coord = [&](int i, int a) {
    const double v = a == 0 ? s.pos[i].x : (a == 1 ? s.pos[i].y : s.pos[i].z);
    double u = (v - lo[a]) / len[a];
    if (per[a]) u -= std::floor(u);
    int c = static_cast<int>(std::floor(u * nc[a]));
    return std::min(std::max(c, 0), nc[a] - 1);
  };
  const long long ncell = 1LL * nc[0] * nc[1] * nc[2];
  std::vector<int> cell(n);
  std::vector<int> start(ncell + 1, 0);
  for (int i = 0; i < n; ++i) {
    cell[i] = (coord(i, 2) * nc[1] + coord(i, 1)) * nc[0] + coord(i, 0);
    ++start[cell[i] + 1];
  }
  for (long long c = 0; c < ncell; ++c) start[c + 1] += start[c];
  std::vector<int> members(n);
  {
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (int i = 0; i < n; ++i) members[fill[cell[i]]++] = i;
  }
  const double r2 = reach * reach;
  const Vec3 L = box.length();
#pragma omp parallel
  {
    std::vector<std::pair<int, int>> local;
    std::vector<long long> nb;
#pragma omp for schedule(dynamic, 64)
    for (long long c = 0; c < ncell; ++c) {
      if (start[c] == start[c + 1]) continue;
      const int cx = static_cast<int>(c % nc[0]), cy = static_cast<int>((c / nc[0]) % nc[1]),
                cz = static_cast<int>(c / (1LL * nc[0] * nc[1]));
      nb.clear();
      for (int dz = -1; dz <= 1; ++dz)
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            int q[3] = {cx + dx, cy + dy, cz + dz};
            bool ok = true;
            for (int a = 0; a < 3; ++a) {
              if (per[a]) q[a] = ((q[a] % nc[a]) + nc[a]) % nc[a];
              else if (q[a] < 0 || q[a] >= nc[a]) ok = false;
            }
            if (!ok) continue;
            const long long cc = (1LL * q[2] * nc[1] + q[1]) * nc[0] + q[0];
            if (cc >= c) nb.push_back(cc);
          }
      std::sort(nb.begin(), nb.end());
      nb.erase(std::unique(nb.begin(), nb.end()), nb.end());
      for (long long cc : nb)
        for (int u = start[c]; u < start[c + 1]; ++u)
          for (int v = (cc == c ? u + 1 : start[cc]); v < start[cc + 1]; ++v) {
            const int i = members[u], j = members[v];
            Vec3 d = s.pos[j] - s.pos[i];
            d.x = min_image(d.x, per[0], L.x);
            d.y = min_image(d.y, per[1], L.y);
            d.z = min_image(d.z, per[2], L.z);
            if (dot(d, d) < r2) local.emplace_back(std::min(i, j), std::max(i, j));
          }
    }
#pragma omp critical
    out.insert(out.end(), local.begin(), local.end());
  }
  std::sort(out.begin(), out.end());
  return out;
}

Vec3 displacement(const PlateletState& s, const Box& box, int i, int j) {
  Vec3 d = s.pos[j] - s.pos[i];
  const Vec3 L = box.length();
  d.x = min_image(d.x, box.periodic[0] && L.x > 0, L.x);
  d.y = min_image(d.y, box.periodic[1] && L.y > 0, L.y);
  d.z = min_image(d.z, box.periodic[2] && L.z > 0, L.z);
  return d;
}

}  // namespace

const char* contact_class_name(int cls) { return cls >= 0 && cls < kNumLawClasses ? kLawClassNames[cls] : "?"; }

int classify_contact(const PlateletContact& c, double tol_deg) {
  // Paper section 3.4, in order.
  if (c.pairs == c.ee) return kContactEE;                   // every interacting pair is edge-edge
  const bool a_face = c.ff + c.edge_b > 0, b_face = c.ff + c.edge_a > 0;
  if (!a_face || !b_face) return kContactEF;                // only edge spheres of one platelet involved
  if (c.pairs == c.ff) return kContactFF;                   // only face-face pairs
  return c.angle_deg <= tol_deg ? kContactFF : kContactEF;  // a mix: by relative orientation
}

const char* ff_separation_name(FFSeparation d) { return d == FFSeparation::kMean ? "mean" : "paper"; }

double ff_separation(Vec3 d, Quat qa, Quat qb, double thickness, FFSeparation how) {
  // The paper (section 3.5): "the shortest distance from the centre of mass of one platelet to the central
  // plane of the other, less the platelet thickness". For parallel platelets both directions agree. For
  // platelets tilted by a small angle (a mixed contact within the tolerance) they differ by about lateral
  // offset x angle (0.5 um x 2 deg = 0.017 um), and the shorter is biased low (below zero for an offset pair);
  // the mean of the two, the mid-planes' separation halfway between the centres, is symmetric and unbiased
  // but is not the paper's number.
  const double da = std::fabs(dot(d, body_normal(qa))), db = std::fabs(dot(d, body_normal(qb)));
  return (how == FFSeparation::kMean ? 0.5 * (da + db) : std::min(da, db)) - thickness;
}

std::vector<int> group_components(int n, const std::vector<std::pair<int, int>>& edges, std::vector<int>& sizes) {
  UnionFind uf(n);
  for (const auto& e : edges) uf.unite(e.first, e.second);
  std::vector<int> root_size(n, 0);
  for (int i = 0; i < n; ++i) ++root_size[uf.find(i)];
  std::vector<int> id(n, -1), root_id(n, -1);
  sizes.clear();
  for (int i = 0; i < n; ++i) {  // in node order: components are numbered by their smallest node
    const int r = uf.find(i);
    if (root_size[r] < 2) continue;
    if (root_id[r] < 0) {
      root_id[r] = static_cast<int>(sizes.size());
      sizes.push_back(root_size[r]);
    }
    id[i] = root_id[r];
  }
  return id;
}

FractalFit fit_stack_sizes(const std::vector<int>& body_sizes, int fit_min_size, int fit_min_count, int fit_max_size) {
  FractalFit f;
  f.range_lo = fit_min_size;
  f.range_hi = fit_max_size;
  f.min_count = fit_min_count;
  std::vector<int> s(body_sizes);
  std::sort(s.begin(), s.end());
  const long long n = static_cast<long long>(s.size());
  for (long long i = 0; i < n;) {
    long long j = i;
    while (j < n && s[j] == s[i]) ++j;
    f.sizes.push_back(s[i]);
    f.count_eq.push_back(j - i);
    f.count_ge.push_back(n - i);
    i = j;
  }
  double sx = 0, sy = 0, sxx = 0, sxy = 0, syy = 0;
  int m = 0;
  for (size_t k = 0; k < f.sizes.size(); ++k) {
    if (f.sizes[k] < fit_min_size || (fit_max_size > 0 && f.sizes[k] > fit_max_size) || f.count_ge[k] < fit_min_count)
      continue;
    const double x = std::log10(static_cast<double>(f.sizes[k])), y = std::log10(static_cast<double>(f.count_ge[k]));
    sx += x; sy += y; sxx += x * x; sxy += x * y; syy += y * y;
    if (m == 0) f.fit_lo = f.sizes[k];
    f.fit_hi = f.sizes[k];
    ++m;
  }
  f.points = m;
  if (m < 2) return f;
  const double vxx = sxx - sx * sx / m, vxy = sxy - sx * sy / m, vyy = syy - sy * sy / m;
  if (vxx <= 0) return f;
  const double slope = vxy / vxx;
  f.D = -slope;
  f.intercept = (sy - slope * sx) / m;
  const double sse = std::max(0.0, vyy - slope * vxy);
  f.r2 = vyy > 0 ? 1 - sse / vyy : 1.0;
  f.D_stderr = m > 2 ? std::sqrt(sse / (m - 2) / vxx) : NAN;
  return f;
}

std::string describe_fit(const FractalFit& f) {
  const std::string range = "sizes " + std::to_string(f.range_lo) + ".." +
                            (f.range_hi > 0 ? std::to_string(f.range_hi) : std::string("largest")) +
                            (f.min_count > 1 ? " with N(>=L) >= " + std::to_string(f.min_count) : std::string());
  if (!f.has_fit())
    return "D: no fit (" + std::to_string(f.points) + " size" + (f.points == 1 ? "" : "s") + " in the range " + range + ")";
  char buf[256];
  if (std::isfinite(f.D_stderr))
    std::snprintf(buf, sizeof buf, "D = %.3f +- %.3f (fit L %d..%d, %d points; range %s)", f.D, f.D_stderr, f.fit_lo,
                  f.fit_hi, f.points, range.c_str());
  else
    std::snprintf(buf, sizeof buf, "D = %.3f (fit L %d..%d, %d points, no error from 2; range %s)", f.D, f.fit_lo,
                  f.fit_hi, f.points, range.c_str());
  return buf;
}

AnalysisResult analyze(const PlateletTemplate& t, const AnalysisOptions& o, const PlateletState& s,
                       const std::vector<Wall>& walls, const Box& box) {
  const auto t0 = std::chrono::steady_clock::now();
  const int prev_threads = omp_get_max_threads();
  if (o.threads > 0) omp_set_num_threads(o.threads);
  AnalysisResult res;
  const int n = s.count();
  res.platelets = n;
  const double thickness = template_thickness(t), bound = template_bounding_radius(t);
  const PairScratch ps(t, o.cutoff);

  // Platelet-platelet contacts.
  const auto cand = candidate_pairs(s, box, 2 * bound + o.cutoff);
  const long long nc = static_cast<long long>(cand.size());
#pragma omp parallel
  {
    std::vector<PlateletContact> local;
#pragma omp for schedule(dynamic, 16)
    for (long long k = 0; k < nc; ++k) {
      const int i = cand[k].first, j = cand[k].second;
      const Vec3 d = displacement(s, box, i, j);
      PlateletContact c;
      if (!pair_contact_grid(ps, d, s.quat[i], s.quat[j], template_variant(s.id[i], t.variants),
                             template_variant(s.id[j], t.variants), c))
        continue;
      c.a = i;
      c.b = j;
      finish_contact(c, o, d, s.quat[i], s.quat[j], thickness);
      local.push_back(c);
    }
#pragma omp critical
    res.contacts.insert(res.contacts.end(), local.begin(), local.end());
  }
  std::sort(res.contacts.begin(), res.contacts.end(),
            [](const PlateletContact& x, const PlateletContact& y) { return x.a != y.a ? x.a < y.a : x.b < y.b; });

  // Platelet-wall contacts.
#pragma omp parallel
  {
    std::vector<WallContact> local;
#pragma omp for schedule(dynamic, 64)
    for (int i = 0; i < n; ++i) {
      const Mat3 r = rotation_matrix(s.quat[i]);
      const Vec3 nrm = body_normal(s.quat[i]);
      for (size_t w = 0; w < walls.size(); ++w) {
        const Wall& wl = walls[w];
        Vec3 dir;
        if (wall_separation(static_cast<int>(wl.type), wl.point, wl.normal, wl.radius, s.pos[i], bound, dir) >= o.cutoff)
          continue;
        WallContact c;
        c.platelet = i;
        c.wall = static_cast<int>(w);
        c.min_gap = 1e300;
        Vec3 near_dir = dir;
        for (int k = 0; k < t.count(); ++k) {
          const double g = wall_separation(static_cast<int>(wl.type), wl.point, wl.normal, wl.radius,
                                           s.pos[i] + r * t.offsets_of_platelet(s.id[i])[k], t.radius[k], dir);
          if (g >= o.cutoff) continue;
          ++c.pairs;
          (t.kind[k] == kFace ? c.face : c.edge)++;
          if (g < c.min_gap) {
            c.min_gap = g;
            near_dir = dir;
          }
        }
        if (c.pairs == 0) continue;
        // Angle between the platelet's plane and the wall's tangent plane = angle between their normals.
        c.angle_deg = std::acos(std::min(1.0, std::fabs(dot(nrm, near_dir)))) * kRadToDeg;
        if (c.edge == 0) c.cls = kContactFW;
        else if (c.face == 0) c.cls = kContactEW;
        else c.cls = c.angle_deg <= o.parallel_tolerance_deg ? kContactFW : kContactEW;
        local.push_back(c);
      }
    }
#pragma omp critical
    res.wall_contacts.insert(res.wall_contacts.end(), local.begin(), local.end());
  }
  std::sort(res.wall_contacts.begin(), res.wall_contacts.end(), [](const WallContact& x, const WallContact& y) {
    return x.platelet != y.platelet ? x.platelet < y.platelet : x.wall < y.wall;
  });
  if (o.threads > 0) omp_set_num_threads(prev_threads);

  // Counts, degrees, stacks.
  res.degree.assign(n, 0);
  res.wall_degree.assign(n, 0);
  std::vector<std::pair<int, int>> cohesive;
  for (const auto& c : res.contacts) {
    ++res.count[c.cls];
    ++res.degree[c.a];
    ++res.degree[c.b];
    if (c.cls == kContactFF) res.ff_separations.push_back(c.ff_separation);
    if (c.cohesive) cohesive.emplace_back(c.a, c.b);
  }
  for (const auto& c : res.wall_contacts) {
    ++res.count[c.cls];
    ++res.wall_degree[c.platelet];
  }
  res.cohesive_ff = static_cast<long long>(cohesive.size());
  res.stack_id = group_components(n, cohesive, res.stack_size);
  res.stacks = static_cast<int>(res.stack_size.size());
  res.free_platelets = static_cast<int>(std::count(res.stack_id.begin(), res.stack_id.end(), -1));
  res.bodies = res.stacks + res.free_platelets;
  const long long npp = static_cast<long long>(res.contacts.size());
  if (n > 0) {
    res.coordination = 2.0 * npp / n;
    res.coordination_with_walls = (2.0 * npp + res.wall_contacts.size()) / n;
  }
  // Bodies: stacks first (their ids), then free platelets. Contacts inside one body do not count; several
  // contacts between the same two bodies count once.
  std::vector<int> body(n);
  int next = res.stacks;
  for (int i = 0; i < n; ++i) body[i] = res.stack_id[i] >= 0 ? res.stack_id[i] : next++;
  std::vector<std::pair<int, int>> bb;
  for (const auto& c : res.contacts) {
    const int x = body[c.a], y = body[c.b];
    if (x != y) bb.emplace_back(std::min(x, y), std::max(x, y));
  }
  std::sort(bb.begin(), bb.end());
  bb.erase(std::unique(bb.begin(), bb.end()), bb.end());
  res.body_contacts = static_cast<long long>(bb.size());
  if (res.bodies > 0) res.body_coordination = 2.0 * res.body_contacts / res.bodies;
  std::vector<int> sizes(res.stack_size);
  sizes.insert(sizes.end(), res.free_platelets, 1);
  res.fractal = fit_stack_sizes(sizes, o.fit_min_size, o.fit_min_count, o.fit_max_size);
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

}  // namespace claydem
