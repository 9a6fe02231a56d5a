// Neighbour lists of the CPU backend: when to rebuild, the platelet broad phase, the sphere-level half Verlet
// list and the wall lists. See cpu_backend.hpp for the data model.
//
// Reach. A list holds every sphere pair whose surface separation is below cutoff + skin at the rebuild; the
// lists are rebuilt as soon as some sphere may have moved skin/2 (displacement_bound of its platelet) or a wall
// may have moved skin/2, so no pair can come within the cutoff unseen. Every filter below is conservative
// with respect to that reach.
//
// Thread mapping: candidate spheres are marked per platelet (one platelet per iteration, so each thread writes
// only its own platelet's flags); the list rows are built over contiguous ranges of sorted spheres, one range
// per thread, and concatenated in thread order, so the lists do not depend on the thread count.
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <stdexcept>

#include "cpu_backend.hpp"

namespace claydem::cpu {

namespace {

constexpr int kParallelPlatelets = 1024;

// How far a wall has moved between two states of it (infinite if it changed shape or orientation).
double wall_motion(const Wall& ref, const Wall& now) {
  if (ref.type != now.type) return INFINITY;
  if (now.type == WallType::Plane) {
    if (ref.normal.x != now.normal.x || ref.normal.y != now.normal.y || ref.normal.z != now.normal.z) return INFINITY;
    return std::fabs(dot(now.point, now.normal) - dot(ref.point, ref.normal));
  }
  return std::fabs(now.radius - ref.radius) + std::hypot(now.point.x - ref.point.x, now.point.y - ref.point.y);
}

struct MinImage {
  Box box;
  Vec3 L;
  explicit MinImage(const Box& b) : box(b), L(b.length()) {}
  Vec3 operator()(Vec3 d) const {
    return {min_image(d.x, box.periodic[0], L.x), min_image(d.y, box.periodic[1], L.y),
            min_image(d.z, box.periodic[2], L.z)};
  }
};

}  // namespace

bool CpuBackend::needs_rebuild() const {
  const double half_skin = 0.5 * setup_.neighbours.skin;
  for (size_t w = 0; w < walls_.size(); ++w)
    if (wall_motion(ref_walls_[w], walls_[w]) > half_skin) return true;
  const double R = setup_.tmpl.bounding_radius;
  const int n = static_cast<int>(pos_.size());
  bool over = false;
#pragma omp parallel for num_threads(threads_) reduction(|| : over) schedule(static) if (n >= kParallelPlatelets)
  for (int p = 0; p < n; ++p)
    over = over || displacement_bound(ref_pos_[p], ref_quat_[p], pos_[p], quat_[p], R) > half_skin;
  return over;
}

// Platelet pairs (p < q) that may hold a sphere pair within reach: bounding spheres within reach (cell index over
// the centres), then the slab test both ways: the other platelet's extent along this one's normal must reach
// this one's slab. With zc, rhoc the largest |z| and in-plane radius of the sphere centres (body frame) and
// c = |n_p . n_q|, the centres of q's spheres lie within rhoc sqrt(1 - c^2) + zc c of q's centre along n_p.
void CpuBackend::broad_phase(std::vector<std::pair<int, int>>& pairs) const {
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size());
  const double skin = setup_.neighbours.skin, cut = law_.shape.cutoff;
  const double plate_reach = 2 * t.bounding_radius + cut + skin;
  const double slab_reach = tmpl_zc_ + 2 * t.max_radius + cut + skin;
  const MinImage mi(setup_.box);
  std::vector<Vec3> normal(nP);
  for (int p = 0; p < nP; ++p) normal[p] = body_normal(quat_[p]);
  CellIndex plates;
  plates.build(pos_, plate_reach, setup_.box);
  pairs.clear();
  for (int p = 0; p < nP; ++p) {
    plates.for_each_near(pos_[p], [&](int q) {
      if (q <= p) return;
      const Vec3 d = mi(pos_[q] - pos_[p]);
      if (dot(d, d) >= plate_reach * plate_reach) return;
      const double c = std::min(1.0, std::fabs(dot(normal[p], normal[q])));
      const double ext = tmpl_rhoc_ * std::sqrt(std::max(0.0, 1.0 - c * c)) + tmpl_zc_ * c;
      if (std::fabs(dot(d, normal[p])) >= ext + slab_reach) return;
      if (std::fabs(dot(d, normal[q])) >= ext + slab_reach) return;
      pairs.emplace_back(p, q);
    });
  }
  std::sort(pairs.begin(), pairs.end());
}

void CpuBackend::rebuild() {
  ++rebuilds_;
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size()), nt = t.count();
  const double skin = setup_.neighbours.skin, cut = law_.shape.cutoff;
  ref_pos_ = pos_;
  ref_quat_ = quat_;
  ref_walls_ = walls_;
  for (int p = 0; p < nP; ++p) rot_[p] = rotation_matrix(quat_[p]);
  const MinImage mi(setup_.box);

  std::vector<std::pair<int, int>> pairs;
  broad_phase(pairs);
  candidate_pairs_ = static_cast<long long>(pairs.size());

  // Partners of each platelet (CSR, both directions).
  std::vector<int> part_start(nP + 1, 0), part(2 * pairs.size());
  for (const auto& pq : pairs) ++part_start[pq.first + 1], ++part_start[pq.second + 1];
  for (int p = 0; p < nP; ++p) part_start[p + 1] += part_start[p];
  {
    std::vector<int> fill(part_start.begin(), part_start.end() - 1);
    for (const auto& pq : pairs) part[fill[pq.first]++] = pq.second, part[fill[pq.second]++] = pq.first;
  }

  // Candidate spheres: a sphere of p is kept if, in the body frame of some partner q, its centre lies within
  // reach of q's slab |z| <= zc and rim rho <= rhoc (reach = its radius + the largest radius + cutoff + skin).
  std::vector<unsigned char> cand(static_cast<size_t>(nP) * nt, 0);
#pragma omp parallel for num_threads(threads_) schedule(dynamic, 4)
  for (int p = 0; p < nP; ++p) {
    unsigned char* flag = cand.data() + static_cast<size_t>(p) * nt;
    for (int k = part_start[p]; k < part_start[p + 1]; ++k) {
      const int q = part[k];
      // u = R_q^T (d + R_p t_i), d = x_p - x_q (minimum image).
      const Vec3 v = transpose_mul(rot_[q], mi(pos_[p] - pos_[q]));
      Mat3 M;  // R_q^T R_p
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
          M.m[3 * i + j] = rot_[q].m[i] * rot_[p].m[j] + rot_[q].m[3 + i] * rot_[p].m[3 + j] +
                           rot_[q].m[6 + i] * rot_[p].m[6 + j];
      for (int i = 0; i < nt; ++i) {
        if (flag[i]) continue;
        const Vec3 u = v + M * t.offset[offset_base_[p] + i];
        const double reach = t.radius[i] + t.max_radius + cut + skin;
        if (std::fabs(u.z) < tmpl_zc_ + reach && u.x * u.x + u.y * u.y < (tmpl_rhoc_ + reach) * (tmpl_rhoc_ + reach))
          flag[i] = 1;
      }
    }
  }

  // Platelet centres shifted by whole periods into the box, for the cell index; the list entries record the
  // shift relative to the unwrapped centres pos_.
  const Box& box = setup_.box;
  const Vec3 L = box.length();
  const double Ls[3] = {L.x, L.y, L.z}, los[3] = {box.lo.x, box.lo.y, box.lo.z};
  const double half_L[3] = {0.5 * L.x, 0.5 * L.y, 0.5 * L.z};
  img_.assign(nP, {0, 0, 0});
  std::vector<int> wraps(3 * static_cast<size_t>(nP), 0);  // whole periods between pos_ and its image in the box
  for (int p = 0; p < nP; ++p) {
    double* im = &img_[p].x;
    const double* x = &pos_[p].x;
    for (int ax = 0; ax < 3; ++ax)
      if (box.periodic[ax]) {
        wraps[3 * p + ax] = static_cast<int>(std::floor((x[ax] - los[ax]) / Ls[ax]));
        im[ax] = -Ls[ax] * wraps[3 * p + ax];
      }
  }

  // Candidate spheres, platelet by platelet in template order: the order of the per-step buffers. A sphere's
  // list partners then lie in the few platelets next to its own, each a contiguous block of ~50 KB, so the
  // pair loop's gathers stay in L2 (a global Morton order interleaves all platelets of a stack and measured
  // ~1.5x slower on the dense benchmark). The cell index, sorted by Morton code, serves the search.
  std::vector<Vec3> pts;
  std::vector<int> plate, tmpl;
  for (int p = 0; p < nP; ++p)
    for (int i = 0; i < nt; ++i)
      if (cand[static_cast<size_t>(p) * nt + i]) {
        pts.push_back(pos_[p] + img_[p] + rot_[p] * t.offset[offset_base_[p] + i]);
        plate.push_back(p);
        tmpl.push_back(i);
      }
  const int nC = static_cast<int>(pts.size());
  CellIndex cells;
  cells.build(pts, 2 * t.max_radius + cut + skin, setup_.box);
  const auto& order = cells.order();
  std::vector<std::uint64_t> key_of(nC);
  for (int j = 0; j < nC; ++j) key_of[order[j]] = cells.keys()[j];

  // Half list: b > a, other platelet, within reach; rows sorted by (platelet of b, b). Each entry keeps the
  // whole-period shift m (per axis) of its minimum image, packed as (mx+128) | (my+128) << 8 | (mz+128) << 16.
  struct Entry {
    int plate, b, shift;
    bool operator<(const Entry& o) const { return plate != o.plate ? plate < o.plate : b < o.b; }
  };
  std::vector<std::vector<Entry>> part_nbr(threads_);
  std::vector<int> row_len(nC, 0);
#pragma omp parallel num_threads(threads_)
  {
    const int tid = omp_get_thread_num(), nth = omp_get_num_threads();
    const int a0 = static_cast<int>(static_cast<long long>(nC) * tid / nth);
    const int a1 = static_cast<int>(static_cast<long long>(nC) * (tid + 1) / nth);
    std::vector<Entry>& out = part_nbr[tid];
    std::vector<Entry> row;
    CellIndex::Range rg[27];
    int n = 0;
    for (int a = a0; a < a1; ++a) {
      if (a == a0 || key_of[a] != key_of[a - 1]) n = cells.ranges_near(pts[a], rg);  // neighbours in the template
      row.clear();                                                                    // often share a cell
      const double ra = t.radius[tmpl[a]];
      for (int k = 0; k < n; ++k)
        for (int j = rg[k].first; j < rg[k].last; ++j) {
          const int b = order[j];
          if (b <= a || plate[b] == plate[a]) continue;
          const double lim = ra + t.radius[tmpl[b]] + cut + skin;
          const Vec3 d = pts[a] - pts[b];
          const double* dv = &d.x;
          double dm[3];
          int kk[3] = {0, 0, 0};
          for (int ax = 0; ax < 3; ++ax) {
            if (box.periodic[ax] && std::fabs(dv[ax]) > half_L[ax])  // (nearbyint is a libm call: rarely needed)
              kk[ax] = static_cast<int>(std::nearbyint(dv[ax] / Ls[ax]));
            dm[ax] = dv[ax] - Ls[ax] * kk[ax];
          }
          if (dm[0] * dm[0] + dm[1] * dm[1] + dm[2] * dm[2] < lim * lim) {
            // The shift for the unwrapped centres pos_ the pair loop uses: k + wraps(a) - wraps(b) periods.
            int m[3];
            for (int ax = 0; ax < 3; ++ax) m[ax] = kk[ax] + wraps[3 * plate[a] + ax] - wraps[3 * plate[b] + ax];
            if (std::abs(m[0]) > 127 || std::abs(m[1]) > 127 || std::abs(m[2]) > 127)
              throw std::runtime_error("CPU backend: two platelets drifted more than 127 periodic boxes apart");
            row.push_back({plate[b], b, (m[0] + 128) | (m[1] + 128) << 8 | (m[2] + 128) << 16});
          }
        }
      std::sort(row.begin(), row.end());
      out.insert(out.end(), row.begin(), row.end());
      row_len[a] = static_cast<int>(row.size());
    }
  }

  // The distinct shifts, numbered.
  std::vector<int> shifts;
  for (const auto& part_list : part_nbr)
    for (const auto& e : part_list) shifts.push_back(e.shift);
  std::sort(shifts.begin(), shifts.end());
  shifts.erase(std::unique(shifts.begin(), shifts.end()), shifts.end());
  if (shifts.size() > 256)
    throw std::runtime_error("CPU backend: more than 256 distinct periodic images in the neighbour list; the periodic box is "
                             "too small for the platelets (make it at least one platelet diameter along each axis)");
  img_table_.assign(3 * std::max<size_t>(shifts.size(), 1), 0.0);
  for (size_t i = 0; i < shifts.size(); ++i)
    for (int ax = 0; ax < 3; ++ax) img_table_[3 * i + ax] = Ls[ax] * (((shifts[i] >> (8 * ax)) & 0xff) - 128);

  // Compaction: keep the candidates that have a list entry (as a or as b), in the same (sorted) order.
  std::vector<int> new_index(nC, -1);
  {
    std::vector<unsigned char> used(nC, 0);
    for (int a = 0; a < nC; ++a) used[a] = row_len[a] > 0;
    for (const auto& part_list : part_nbr)
      for (const auto& e : part_list) used[e.b] = 1;
    int n = 0;
    for (int a = 0; a < nC; ++a)
      if (used[a]) new_index[a] = n++;
    s_plate_.resize(n); s_tmpl_.resize(n); s_kind_.resize(n); s_lev_.resize(n);
    nbr_start_.assign(n + 1, 0);
    for (int a = 0; a < nC; ++a) {
      const int i = new_index[a];
      if (i < 0) continue;
      s_plate_[i] = plate[a];
      s_tmpl_[i] = tmpl[a];
      s_kind_[i] = t.kind[tmpl[a]];
      s_lev_[i].w = t.radius[tmpl[a]];
      nbr_start_[i + 1] = row_len[a];
    }
    for (int i = 0; i < n; ++i) nbr_start_[i + 1] += nbr_start_[i];
    nbr_.resize(nbr_start_[n]);
    nbr_img_.resize(nbr_start_[n]);
    long long off = 0;
    for (const auto& part_list : part_nbr)
      for (const auto& e : part_list) {
        nbr_[off] = new_index[e.b];
        nbr_img_[off] = static_cast<unsigned char>(std::lower_bound(shifts.begin(), shifts.end(), e.shift) - shifts.begin());
        ++off;
      }
  }

  // That is the outer list; the pair loop reads the pruned list that prune() derives from it.
  outer_start_.swap(nbr_start_);
  outer_nbr_.swap(nbr_);
  outer_img_.swap(nbr_img_);
  prune_due_ = true;
  const int nS = static_cast<int>(s_plate_.size());

  build_wall_lists();
  plate_active_.assign(nP, 0);
  for (int i = 0; i < nS; ++i) plate_active_[s_plate_[i]] = 1;
  for (const auto& w : wall_items_) plate_active_[w.plate] = 1;
}

// Dynamic pruning (two-level Verlet list). The outer list holds pairs within cutoff + skin at the rebuild;
// the list the pair loop reads holds those of its entries within cutoff + inner skin at the last prune
// (inner skin = kInnerSkinFraction x skin), re-pruned once some platelet may have moved half the inner skin
// since. A pruned entry cannot come within the cutoff before that, by the same argument as for the skin. On
// the dense benchmark this drops ~40% of the entries from every step for a filter pass every few tens of steps.
double CpuBackend::inner_skin() const { return kInnerSkinFraction * setup_.neighbours.skin; }

bool CpuBackend::needs_prune() const {
  if (prune_due_) return true;
  const double half = 0.5 * inner_skin();
  const double R = setup_.tmpl.bounding_radius;
  const int n = static_cast<int>(pos_.size());
  bool over = false;
#pragma omp parallel for num_threads(threads_) reduction(|| : over) schedule(static) if (n >= kParallelPlatelets)
  for (int p = 0; p < n; ++p)
    over = over || displacement_bound(prune_pos_[p], prune_quat_[p], pos_[p], quat_[p], R) > half;
  return over;
}

// Needs current sphere positions (update_sphere_positions). Keeps the order of the outer list.
void CpuBackend::prune() {
  ++prunes_;
  prune_due_ = false;
  prune_pos_ = pos_;
  prune_quat_ = quat_;
  const double reach = law_.shape.cutoff + inner_skin();
  const int nS = static_cast<int>(s_plate_.size());
  const Sphere4* lv = s_lev_.data();
  const Vec3* cen = pos_.data();
  const double* shift = img_table_.data();
  nbr_start_.assign(nS + 1, 0);
  nbr_.clear();
  nbr_img_.clear();
  for (int a = 0; a < nS; ++a) {
    for (long long e = outer_start_[a]; e < outer_start_[a + 1]; ++e) {
      const int b = outer_nbr_[e];
      const double* sh = shift + 3 * outer_img_[e];
      const Vec3 ca = cen[s_plate_[a]], cb = cen[s_plate_[b]];
      const double dx = ((ca.x - cb.x) - sh[0]) + (lv[a].x - lv[b].x);
      const double dy = ((ca.y - cb.y) - sh[1]) + (lv[a].y - lv[b].y);
      const double dz = ((ca.z - cb.z) - sh[2]) + (lv[a].z - lv[b].z);
      const double lim = lv[a].w + lv[b].w + reach;
      if (dx * dx + dy * dy + dz * dz < lim * lim) {
        nbr_.push_back(b);
        nbr_img_.push_back(outer_img_[e]);
      }
    }
    nbr_start_[a + 1] = static_cast<long long>(nbr_.size());
  }

  owner_.resize(nbr_.size());
  long long longest = 0;
  for (int i = 0; i < nS; ++i) {
    std::fill(owner_.begin() + nbr_start_[i], owner_.begin() + nbr_start_[i + 1], i);
    longest = std::max(longest, nbr_start_[i + 1] - nbr_start_[i]);
  }
  chunk_cap_ = std::max<long long>(256, longest);
  scratch_.resize(static_cast<size_t>(threads_) * 5 * chunk_cap_);

  // Rows split over threads by list entries, so each thread gets an equal share of the pair loop.
  row_split_.assign(threads_ + 1, nS);
  row_split_[0] = 0;
  for (int th = 1; th < threads_; ++th) {
    const long long target = static_cast<long long>(nbr_.size()) * th / threads_;
    row_split_[th] = static_cast<int>(std::lower_bound(nbr_start_.begin(), nbr_start_.end(), target) - nbr_start_.begin());
    row_split_[th] = std::min(std::max(row_split_[th], row_split_[th - 1]), nS);
  }
}

// Wall items: spheres whose separation from the wall is below cutoff + skin. A platelet is tested sphere by
// sphere only if its extent reaches that far: for a plane with normal N, the sphere centres lie within
// rhoc sqrt(1 - c^2) + zc c of the platelet centre along N (c = |n . N|); for the cylinder, within the bounding
// radius of the axis distance.
void CpuBackend::build_wall_lists() {
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size()), nt = t.count();
  const double reach = law_.shape.cutoff + setup_.neighbours.skin;
  wall_items_.clear();
  for (int w = 0; w < static_cast<int>(walls_.size()); ++w) {
    const Wall& wl = walls_[w];
    const int type = static_cast<int>(wl.type);
    for (int p = 0; p < nP; ++p) {
      Vec3 dir;
      const double centre_sep = wall_separation(type, wl.point, wl.normal, wl.radius, pos_[p], 0.0, dir);
      double ext = t.bounding_radius;
      if (wl.type == WallType::Plane) {
        const double c = std::min(1.0, std::fabs(dot(body_normal(quat_[p]), wl.normal)));
        ext = tmpl_rhoc_ * std::sqrt(std::max(0.0, 1.0 - c * c)) + tmpl_zc_ * c + t.max_radius;
      }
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
