// Pair lists of the CPU backend: when to rebuild, the platelet broad phase, the per-platelet-pair narrow phase
// in the body frame (template index pairs), the per-pair pruning and the wall lists. See cpu_backend.hpp for the
// data model and include/claydem/rigid_pairs.hpp for the relative pose.
//
// Reach and validity. A platelet pair's list holds every template pair (a, b) whose surface separation is below
// cutoff + skin at the rebuild. In i's body frame only j's spheres move, each by at most
// relative_motion_bound(pose at the rebuild, pose now, R_b), so the list stays complete while that bound is
// below the skin (the full skin: nothing moves on i's side); the sum of the two platelets' own displacement
// bounds (rigid_body.hpp) bounds the same change, and the smaller of the two is used. A pair whose spheres were all further apart than a
// lower bound s (bounding spheres, slabs) may take more: threshold = max(skin, s - cutoff). Platelet pairs not
// in the list had bounding spheres more than 2 R_b + cutoff + skin + margin apart (margin: kBroadMarginSkins
// skins): they can only interact once some centre has moved (skin + margin)/2 (rotation does not move a
// bounding sphere). Wall items: a sphere of p approaches a
// wall by at most p's displacement bound plus the wall's motion; the threshold per (platelet, wall) is
// max(skin, lower bound of the separation at the rebuild - cutoff). Every filter below is conservative with
// respect to these reaches.
//
// Thread mapping: the narrow phase runs one platelet pair per iteration into that pair's own buffers, which are
// concatenated in pair order, so the lists do not depend on the thread count.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <stdexcept>

#include "cpu_backend.hpp"

namespace claydem::cpu {

namespace {

constexpr int kParallelPlatelets = 1024;
// Per-pair cost of the pair loop in list entries (relative pose, prune check, reduction): for the thread split.
constexpr long long kPairOverheadEntries = 24;
// The broad phase lists platelet pairs whose bounding spheres come within cutoff + skin + this many skins: a pair
// that is not listed then needs its centres to close in by skin + margin before it can interact, so new pairs
// force a rebuild only once some centre has moved (skin + margin)/2, and the rebuilds follow the relative
// motion of the pairs that are close. Listed pairs far apart cost their rebuild check alone (a sum of two
// displacement bounds against their threshold).
constexpr double kBroadMarginSkins = 10;
// Side of the square sphere clusters of the narrow phase (um): ~25 clusters of ~40 spheres on the 1 um platelet.
constexpr double kClusterSize = 0.2;

// How far a wall has moved between two states of it (infinite if it changed shape or orientation).
double wall_motion(const Wall& ref, const Wall& now) {
  if (ref.type != now.type) return INFINITY;
  if (now.type == WallType::Plane) {
    if (ref.normal.x != now.normal.x || ref.normal.y != now.normal.y || ref.normal.z != now.normal.z) return INFINITY;
    return std::fabs(dot(now.point, now.normal) - dot(ref.point, ref.normal));
  }
  return std::fabs(now.radius - ref.radius) + std::hypot(now.point.x - ref.point.x, now.point.y - ref.point.y);
}

bool finite_pose(Vec3 x, Quat q) {
  return std::isfinite(x.x) && std::isfinite(x.y) && std::isfinite(x.z) && std::isfinite(q.w) && std::isfinite(q.x) &&
         std::isfinite(q.y) && std::isfinite(q.z);
}

}  // namespace

// The in-plane cell grid of each variant's sphere centres. Cells are 2 max_radius + cutoff + skin wide, so
// every sphere within reach of a point lies in the 3 x 3 cells around the point's cell.
void CpuBackend::build_template_grids() {
  const PlateletTemplate& t = setup_.tmpl;
  const int nt = t.count();
  const double h = 2 * t.max_radius + law_.shape.cutoff + setup_.neighbours.skin;
  grid_.assign(t.variants, TemplateGrid{});
  for (int v = 0; v < t.variants; ++v) {
    TemplateGrid& g = grid_[v];
    const Sphere4* s = tmpl4_.data() + static_cast<size_t>(v) * nt;
    double x0 = INFINITY, y0 = INFINITY, x1 = -INFINITY, y1 = -INFINITY;
    for (int i = 0; i < nt; ++i) {
      x0 = std::min(x0, s[i].x); x1 = std::max(x1, s[i].x);
      y0 = std::min(y0, s[i].y); y1 = std::max(y1, s[i].y);
    }
    g.h = h;
    g.x0 = x0;
    g.y0 = y0;
    g.nx = static_cast<int>(std::floor((x1 - x0) / h)) + 1;
    g.ny = static_cast<int>(std::floor((y1 - y0) / h)) + 1;
    std::vector<int> cell(nt);
    g.start.assign(static_cast<size_t>(g.nx) * g.ny + 1, 0);
    for (int i = 0; i < nt; ++i) {
      const int cx = std::min(g.nx - 1, static_cast<int>(std::floor((s[i].x - x0) / h)));
      const int cy = std::min(g.ny - 1, static_cast<int>(std::floor((s[i].y - y0) / h)));
      cell[i] = cy * g.nx + cx;
      ++g.start[cell[i] + 1];
    }
    for (size_t c = 0; c + 1 < g.start.size(); ++c) g.start[c + 1] += g.start[c];
    g.sphere.resize(nt);
    std::vector<int> fill(g.start.begin(), g.start.end() - 1);
    for (int i = 0; i < nt; ++i) g.sphere[fill[cell[i]]++] = static_cast<std::uint16_t>(i);  // ascending per cell

    // Clusters.
    const int mx = static_cast<int>(std::floor((x1 - x0) / kClusterSize)) + 1;
    const int my = static_cast<int>(std::floor((y1 - y0) / kClusterSize)) + 1;
    std::vector<std::vector<std::uint16_t>> members(static_cast<size_t>(mx) * my);
    for (int i = 0; i < nt; ++i) {
      const int cx = std::min(mx - 1, static_cast<int>(std::floor((s[i].x - x0) / kClusterSize)));
      const int cy = std::min(my - 1, static_cast<int>(std::floor((s[i].y - y0) / kClusterSize)));
      members[static_cast<size_t>(cy) * mx + cx].push_back(static_cast<std::uint16_t>(i));
    }
    g.bound.clear();
    g.cluster_start.assign(1, 0);
    g.cluster_sphere.clear();
    for (const auto& m : members) {
      if (m.empty()) continue;
      Vec3 c{0, 0, 0};
      for (auto i : m) c += Vec3{s[i].x, s[i].y, s[i].z};
      c = (1.0 / m.size()) * c;
      double rad = 0;
      for (auto i : m) rad = std::max(rad, norm(Vec3{s[i].x, s[i].y, s[i].z} - c) + std::fabs(s[i].w));
      g.bound.push_back({c.x, c.y, c.z, rad});
      g.cluster_sphere.insert(g.cluster_sphere.end(), m.begin(), m.end());
      g.cluster_start.push_back(static_cast<int>(g.cluster_sphere.size()));
    }
  }
}

// Rotation matrices and, per platelet pair, the relative pose of j in i's frame and the relative orientation:
// for every pair (all_pairs, at a rebuild) or for the pairs with list entries (per step; needs_rebuild()
// forms the others' only when their platelets' own displacement bounds do not already clear them).
// Returns false if some platelet pose is not finite.
bool CpuBackend::update_poses(bool all_pairs) {
  const int nP = static_cast<int>(pos_.size());
  bool ok = true;
#pragma omp parallel for num_threads(threads_) schedule(static) reduction(&& : ok) if (nP >= kParallelPlatelets)
  for (int p = 0; p < nP; ++p) {
    rot_[p] = rotation_matrix(quat_[p]);
    ok = ok && finite_pose(pos_[p], quat_[p]);
  }
  const long long nPairs = static_cast<long long>(pairs_.size());
  pose_.resize(nPairs);
  rel_q_.resize(nPairs);
#pragma omp parallel for num_threads(threads_) schedule(static) if (nPairs >= 4 * kParallelPlatelets)
  for (long long k = 0; k < nPairs; ++k) {
    const PlatePair& pp = pairs_[k];
    if (!all_pairs && pp.n_outer == 0) continue;
    pose_[k] = relative_pose(rot_[pp.i], rot_[pp.j], (pos_[pp.j] + pp.shift) - pos_[pp.i]);
    rel_q_[k] = relative_quat(quat_[pp.i], quat_[pp.j]);
  }
  return ok;
}

// Needs update_poses() of the current state.
bool CpuBackend::needs_rebuild() {
  const double skin = setup_.neighbours.skin, centre_limit = 0.5 * (skin + kBroadMarginSkins * skin);
  const double R = setup_.tmpl.bounding_radius;
  const int nP = static_cast<int>(pos_.size()), nW = static_cast<int>(walls_.size());
  std::vector<double> wm(nW);
  for (int w = 0; w < nW; ++w) wm[w] = wall_motion(ref_walls_[w], walls_[w]);
  disp_.resize(nP);
  bool over = false;
  // New platelet pairs: a centre moved (skin + margin)/2. Walls: displacement bound plus wall motion past the threshold.
#pragma omp parallel for num_threads(threads_) reduction(|| : over) schedule(static) if (nP >= kParallelPlatelets)
  for (int p = 0; p < nP; ++p) {
    disp_[p] = displacement_bound(ref_pos_[p], ref_quat_[p], pos_[p], quat_[p], R);
    bool o = norm(pos_[p] - ref_pos_[p]) >= centre_limit;
    for (int w = 0; w < nW; ++w) o = o || disp_[p] + wm[w] >= wall_threshold_[static_cast<size_t>(p) * nW + w];
    over = over || o;
  }
  if (over) return true;
  // Listed platelet pairs: a sphere pair's separation has changed by at most the motion of j in i's frame, and
  // by at most the sum of the two platelets' own displacement bounds; the smaller one counts. (The first is
  // the smaller for a stack moving together; the second for far-apart pairs turning independently, where i's
  // rotation swings j's whole lever arm.)
  const long long nPairs = static_cast<long long>(pairs_.size());
#pragma omp parallel for num_threads(threads_) reduction(|| : over) schedule(static) if (nPairs >= 4 * kParallelPlatelets)
  for (long long k = 0; k < nPairs; ++k) {
    const PlatePair& pp = pairs_[k];
    if (over || disp_[pp.i] + disp_[pp.j] < pp.threshold) continue;
    Quat q = rel_q_[k];
    Vec3 t = pose_[k].t;
    if (pp.n_outer == 0) {  // pose not formed by update_poses()
      q = relative_quat(quat_[pp.i], quat_[pp.j]);
      t = transpose_mul(rot_[pp.i], (pos_[pp.j] + pp.shift) - pos_[pp.i]);
    }
    over = relative_motion_bound(pp.ref_q, pp.ref_t, q, t, R) >= pp.threshold;
  }
  return over;
}

// Narrow phase of one platelet pair at its current pose: the clusters of j that reach i's slab and rim, in them
// the spheres b of j inside i's slab and rim (within the reach of b), each looked up in the cells of i's
// template grid within its in-plane reach (at most 3 x 3). Entries come out cluster by cluster of j (spheres
// of j near each other stay together in the list), then cell by cell of i.
void CpuBackend::narrow_phase(int k, std::vector<std::uint16_t>& ea, std::vector<std::uint16_t>& eb) const {
  const PlateletTemplate& t = setup_.tmpl;
  const PlatePair& pp = pairs_[k];
  const RelPose& P = pose_[k];
  const int nt = t.count();
  const double cut = law_.shape.cutoff, skin = setup_.neighbours.skin;
  const Sphere4* A = tmpl4_.data() + offset_base_[pp.i];
  const Sphere4* B = tmpl4_.data() + offset_base_[pp.j];
  const TemplateGrid& g = grid_[offset_base_[pp.i] / nt];
  const TemplateGrid& gj = grid_[offset_base_[pp.j] / nt];
  // u: position of a point of j in i's frame; inside(): within `reach` of i's slab and rim.
  auto place = [&](const Sphere4& o) { return P.R * Vec3{o.x, o.y, o.z} + P.t; };
  auto inside = [&](Vec3 u, double reach) {
    return std::fabs(u.z) < tmpl_zc_ + reach && u.x * u.x + u.y * u.y < (tmpl_rhoc_ + reach) * (tmpl_rhoc_ + reach);
  };
  ea.reserve(4 * nt);
  eb.reserve(4 * nt);
  const int nClusters = static_cast<int>(gj.bound.size());
  for (int c = 0; c < nClusters; ++c) {
    if (!inside(place(gj.bound[c]), gj.bound[c].w + t.max_radius + cut + skin)) continue;
    for (int m = gj.cluster_start[c]; m < gj.cluster_start[c + 1]; ++m) {
      const int b = gj.cluster_sphere[m];
      const Sphere4 ob = B[b];
      const double rb = std::fabs(ob.w);
      const Vec3 u = place(ob);
      if (!inside(u, rb + t.max_radius + cut + skin)) continue;
      // In-plane reach: the largest reach less what the height above i's slab already uses (a face-to-face
      // neighbour 0.04 um above needs ~1-4 cells instead of 3 x 3).
      const double lim_max = rb + t.max_radius + cut + skin, dz = std::max(0.0, std::fabs(u.z) - tmpl_zc_);
      const double reach_xy = std::sqrt(std::max(0.0, lim_max * lim_max - dz * dz));
      const int x_lo = std::max(0, static_cast<int>(std::floor((u.x - reach_xy - g.x0) / g.h)));
      const int x_hi = std::min(g.nx - 1, static_cast<int>(std::floor((u.x + reach_xy - g.x0) / g.h)));
      const int y_lo = std::max(0, static_cast<int>(std::floor((u.y - reach_xy - g.y0) / g.h)));
      const int y_hi = std::min(g.ny - 1, static_cast<int>(std::floor((u.y + reach_xy - g.y0) / g.h)));
      for (int y = y_lo; y <= y_hi; ++y)
        for (int x = x_lo; x <= x_hi; ++x) {
          const int cell = y * g.nx + x;
          for (int s = g.start[cell]; s < g.start[cell + 1]; ++s) {
            const int a = g.sphere[s];
            const Sphere4 oa = A[a];
            const Vec3 d = Vec3{oa.x, oa.y, oa.z} - u;  // o_a - (R o_b + t)
            const double lim = std::fabs(oa.w) + rb + cut + skin;
            if (dot(d, d) < lim * lim) {
              ea.push_back(static_cast<std::uint16_t>(a));
              eb.push_back(static_cast<std::uint16_t>(b));
            }
          }
        }
    }
  }
}

void CpuBackend::rebuild() {
  ++rebuilds_;
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size());
  const double skin = setup_.neighbours.skin, cut = law_.shape.cutoff;
  ref_pos_ = pos_;
  ref_quat_ = quat_;
  ref_walls_ = walls_;
  for (int p = 0; p < nP; ++p) rot_[p] = rotation_matrix(quat_[p]);

  // Broad phase over the platelets with a finite pose (a non-finite one interacts with nothing; the guards
  // report it).
  const double plate_reach = 2 * t.bounding_radius + cut + skin + kBroadMarginSkins * skin;
  std::vector<int> live;
  std::vector<Vec3> live_pos;
  for (int p = 0; p < nP; ++p)
    if (finite_pose(pos_[p], quat_[p])) {
      live.push_back(p);
      live_pos.push_back(pos_[p]);
    } else {
      guard_nonfinite_ = true;
    }
  CellIndex plates;
  plates.build(live_pos, plate_reach, setup_.box);
  const Box& box = setup_.box;
  const Vec3 L = box.length();
  const double Ls[3] = {L.x, L.y, L.z};
  std::vector<PlatePair> cand;
  for (size_t li = 0; li < live.size(); ++li) {
    const int p = live[li];
    plates.for_each_near(pos_[p], [&](int lq) {
      const int q = live[lq];
      if (q <= p) return;
      // The minimum image of q, then every image next to it within reach (several only in boxes shorter than
      // two reaches). That finds all of them for periodic lengths down to 2/3 of the reach (~0.72 um); a
      // platelet's own images are not evaluated (as in reference_forces()): with lengths below 2 R_b + cutoff
      // a platelet would touch itself.
      const Vec3 raw = pos_[q] - pos_[p];
      const double* rv = &raw.x;
      int k0[3] = {0, 0, 0};
      for (int ax = 0; ax < 3; ++ax)
        if (box.periodic[ax]) k0[ax] = -static_cast<int>(std::nearbyint(rv[ax] / Ls[ax]));
      const int span[3] = {box.periodic[0] ? 1 : 0, box.periodic[1] ? 1 : 0, box.periodic[2] ? 1 : 0};
      for (int mx = -span[0]; mx <= span[0]; ++mx)
        for (int my = -span[1]; my <= span[1]; ++my)
          for (int mz = -span[2]; mz <= span[2]; ++mz) {
            const Vec3 shift{Ls[0] * (k0[0] + mx) * span[0], Ls[1] * (k0[1] + my) * span[1],
                             Ls[2] * (k0[2] + mz) * span[2]};
            const Vec3 d = (pos_[q] + shift) - pos_[p];
            if (dot(d, d) >= plate_reach * plate_reach) continue;
            PlatePair pp{};
            pp.i = p;
            pp.j = q;
            pp.shift = shift;
            cand.push_back(pp);
          }
    });
  }
  for (const auto& pp : pairs_) prunes_done_ += pp.prunes;
  std::sort(cand.begin(), cand.end(), [](const PlatePair& a, const PlatePair& b) {
    if (a.i != b.i) return a.i < b.i;
    if (a.j != b.j) return a.j < b.j;
    if (a.shift.x != b.shift.x) return a.shift.x < b.shift.x;
    if (a.shift.y != b.shift.y) return a.shift.y < b.shift.y;
    return a.shift.z < b.shift.z;
  });
  pairs_.swap(cand);
  const int nPairs = static_cast<int>(pairs_.size());
  update_poses(true);

  // Per pair: the lower bound of its sphere separations (bounding spheres; slabs: i's sphere centres lie in
  // |z| <= zc of i's frame, j's within rhoc sqrt(1 - c^2) + zc c of t_z along i's normal, c = |n_i . n_j|, and
  // the same in j's frame), the rebuild threshold, and the narrow phase where the bound is within reach.
  std::vector<std::vector<std::uint16_t>> pa(nPairs), pb(nPairs);
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 4)
  for (int k = 0; k < nPairs; ++k) {
    PlatePair& pp = pairs_[k];
    const RelPose& P = pose_[k];
    const double c = std::min(1.0, std::fabs(P.R.m[8]));
    const double ext = tmpl_rhoc_ * std::sqrt(std::max(0.0, 1.0 - c * c)) + tmpl_zc_ * c;
    const double tzj = P.R.m[2] * P.t.x + P.R.m[5] * P.t.y + P.R.m[8] * P.t.z;  // (R^T t).z: -x_i along n_j
    const double slab_i = std::fabs(P.t.z) - ext - tmpl_zc_ - 2 * t.max_radius;
    const double slab_j = std::fabs(tzj) - ext - tmpl_zc_ - 2 * t.max_radius;
    const double sep_lb = std::max({norm(P.t) - 2 * t.bounding_radius, slab_i, slab_j});
    pp.threshold = std::max(skin, sep_lb - cut);
    pp.ref_q = pp.prune_q = rel_q_[k];
    pp.ref_t = pp.prune_t = P.t;
    pp.prunes = 0;
    if (sep_lb < cut + skin) narrow_phase(k, pa[k], pb[k]);
  }
  long long total = 0;
  for (int k = 0; k < nPairs; ++k) {
    pairs_[k].start = total;
    pairs_[k].n_outer = static_cast<int>(pa[k].size());
    total += pairs_[k].n_outer;
  }
  ent_a_.resize(total);
  ent_b_.resize(total);
  for (int k = 0; k < nPairs; ++k) {
    std::copy(pa[k].begin(), pa[k].end(), ent_a_.begin() + pairs_[k].start);
    std::copy(pb[k].begin(), pb[k].end(), ent_b_.begin() + pairs_[k].start);
  }
  prn_a_.resize(total);
  prn_b_.resize(total);
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 16)
  for (int k = 0; k < nPairs; ++k) {
    prune_pair(k, pose_[k]);
    pairs_[k].prunes = 0;  // the list's own first prune, not counted
  }

  // Pairs split over threads in equal shares of list entries (plus a per-pair overhead).
  pair_split_.assign(threads_ + 1, nPairs);
  pair_split_[0] = 0;
  {
    std::vector<long long> cum(nPairs + 1, 0);
    for (int k = 0; k < nPairs; ++k) cum[k + 1] = cum[k] + pairs_[k].n_outer + kPairOverheadEntries;
    for (int th = 1; th < threads_; ++th) {
      const long long target = cum[nPairs] * th / threads_;
      pair_split_[th] = static_cast<int>(std::lower_bound(cum.begin(), cum.end(), target) - cum.begin());
      pair_split_[th] = std::min(std::max(pair_split_[th], pair_split_[th - 1]), nPairs);
    }
  }

  build_wall_lists();
  plate_active_.assign(nP, 0);
  for (const auto& pp : pairs_)
    if (pp.n_outer > 0) plate_active_[pp.i] = plate_active_[pp.j] = 1;
  for (const auto& w : wall_items_) plate_active_[w.plate] = 1;
}

// Per-pair dynamic pruning (two-level list): the pair loop reads the pair's entries within cutoff + inner skin
// (inner skin = kInnerSkinFraction x skin) at its last prune, and the pair is re-pruned once j may have moved the
// inner skin in i's frame since then. A pruned entry cannot come within the cutoff before that. Keeps the order
// of the outer list.
void CpuBackend::prune_pair(int k, const RelPose& P) {
  PlatePair& pp = pairs_[k];
  ++pp.prunes;
  pp.prune_q = rel_q_[k];
  pp.prune_t = P.t;
  const double reach = law_.shape.cutoff + kInnerSkinFraction * setup_.neighbours.skin;
  const Sphere4* A = tmpl4_.data() + offset_base_[pp.i];
  const Sphere4* B = tmpl4_.data() + offset_base_[pp.j];
  const std::uint16_t* ea = ent_a_.data() + pp.start;
  const std::uint16_t* eb = ent_b_.data() + pp.start;
  std::uint16_t* oa = prn_a_.data() + pp.start;
  std::uint16_t* ob = prn_b_.data() + pp.start;
  // Two passes: the distance test over all entries (vectorised), then a branch-free compaction (each entry is
  // written at the next free slot, which advances only for the kept ones; slot <= entry, so in bounds).
  thread_local std::vector<unsigned char> keep;
  keep.resize(pp.n_outer);
  unsigned char* __restrict kp = keep.data();
  const double R0 = P.R.m[0], R1 = P.R.m[1], R2 = P.R.m[2], R3 = P.R.m[3], R4 = P.R.m[4], R5 = P.R.m[5],
               R6 = P.R.m[6], R7 = P.R.m[7], R8 = P.R.m[8], t0 = P.t.x, t1 = P.t.y, t2 = P.t.z;
#pragma omp simd
  for (int e = 0; e < pp.n_outer; ++e) {
    const int ia = ea[e], ib = eb[e];
    const double bx = B[ib].x, by = B[ib].y, bz = B[ib].z;
    const double dx = A[ia].x - (((R0 * bx + R1 * by) + R2 * bz) + t0);
    const double dy = A[ia].y - (((R3 * bx + R4 * by) + R5 * bz) + t1);
    const double dz = A[ia].z - (((R6 * bx + R7 * by) + R8 * bz) + t2);
    const double lim = std::fabs(A[ia].w) + std::fabs(B[ib].w) + reach;
    kp[e] = dx * dx + dy * dy + dz * dz < lim * lim ? 1 : 0;
  }
  int n = 0;
  for (int e = 0; e < pp.n_outer; ++e) {
    oa[n] = ea[e];
    ob[n] = eb[e];
    n += kp[e];
  }
  pp.n_pruned = n;
}

// Wall items: spheres whose separation from the wall is below cutoff + skin. A platelet is tested sphere by
// sphere only if its extent reaches that far: for a plane with normal N, the sphere centres lie within
// rhoc sqrt(1 - c^2) + zc c of the platelet centre along N (c = |n . N|); for the cylinder, within the bounding
// radius of the axis distance. The same lower bound of the separation gives the rebuild threshold.
void CpuBackend::build_wall_lists() {
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size()), nt = t.count(), nW = static_cast<int>(walls_.size());
  const double skin = setup_.neighbours.skin, reach = law_.shape.cutoff + skin;
  wall_items_.clear();
  wall_threshold_.assign(static_cast<size_t>(nP) * nW, skin);
  for (int w = 0; w < nW; ++w) {
    const Wall& wl = walls_[w];
    const int type = static_cast<int>(wl.type);
    for (int p = 0; p < nP; ++p) {
      if (!finite_pose(pos_[p], quat_[p])) continue;
      Vec3 dir;
      const double centre_sep = wall_separation(type, wl.point, wl.normal, wl.radius, pos_[p], 0.0, dir);
      double ext = t.bounding_radius;
      if (wl.type == WallType::Plane) {
        const double c = std::min(1.0, std::fabs(dot(body_normal(quat_[p]), wl.normal)));
        ext = tmpl_rhoc_ * std::sqrt(std::max(0.0, 1.0 - c * c)) + tmpl_zc_ * c + t.max_radius;
      }
      wall_threshold_[static_cast<size_t>(p) * nW + w] = std::max(skin, centre_sep - ext - law_.shape.cutoff);
      if (centre_sep - ext >= reach) continue;
      for (int i = 0; i < nt; ++i) {
        const double sep = wall_separation(type, wl.point, wl.normal, wl.radius, pos_[p] + rot_[p] * t.offset[offset_base_[p] + i],
                                           t.radius[i], dir);
        if (sep < reach) wall_items_.push_back({w, p, i});
      }
    }
  }
}

}  // namespace claydem::cpu
