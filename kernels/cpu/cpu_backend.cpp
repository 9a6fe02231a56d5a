#include "cpu_backend.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace claydem::cpu {

namespace {
constexpr int kAcc = 7;  // fx fy fz tx ty tz sum|f|
}

void CpuBackend::initialize(const BackendSetup& setup, const PlateletState& state) {
  setup_ = setup;
  law_ = setup.law;
  walls_ = setup.walls;
  threads_ = setup.threads > 0 ? setup.threads : omp_get_max_threads();
  steps_ = rebuilds_ = 0;
  times_ = PhaseTimes{};
  upload(state);
}

void CpuBackend::upload(const PlateletState& s) {
  pos_ = s.pos; vel_ = s.vel; angmom_ = s.angmom; quat_ = s.quat; id_ = s.id;
  const int n = s.count();
  force_.assign(n, {0, 0, 0});
  torque_.assign(n, {0, 0, 0});
  contact_sum_.assign(n, 0);
  wall_force_.assign(walls_.size(), {0, 0, 0});
  wall_force_sum_.assign(walls_.size(), {0, 0, 0});
  wall_normal_.assign(walls_.size(), 0.0);
  wall_normal_sum_.assign(walls_.size(), 0.0);
  wall_force_samples_ = 0;
  rebuild();
  forces_valid_ = false;
}

void CpuBackend::download(PlateletState& s) {
  if (!forces_valid_) compute_forces();
  s.pos = pos_; s.vel = vel_; s.angmom = angmom_; s.quat = quat_; s.id = id_;
  s.force = force_; s.torque = torque_;
}

void CpuBackend::set_walls(const std::vector<Wall>& walls) {
  if (walls.size() != walls_.size()) throw std::invalid_argument("set_walls: the number of walls changed");
  walls_ = walls;
  forces_valid_ = false;
}

bool CpuBackend::needs_rebuild() const {
  const double half_skin = 0.5 * setup_.neighbours.skin;
  for (size_t w = 0; w < walls_.size(); ++w)
    if (walls_[w].type == WallType::Plane &&
        std::fabs(dot(walls_[w].point, walls_[w].normal) - ref_wall_pos_[w]) > half_skin)
      return true;
  const double R = setup_.tmpl.bounding_radius;
  const int n = static_cast<int>(pos_.size());
  bool over = false;
#pragma omp parallel for num_threads(threads_) reduction(|| : over) schedule(static)
  for (int p = 0; p < n; ++p) over = over || displacement_bound(ref_pos_[p], ref_quat_[p], pos_[p], quat_[p], R) > half_skin;
  return over;
}

void CpuBackend::rebuild() {
  ++rebuilds_;
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size());
  const double skin = setup_.neighbours.skin, cut = law_.shape.cutoff;
  ref_pos_ = pos_;
  ref_quat_ = quat_;
  ref_wall_pos_.resize(walls_.size());
  for (size_t w = 0; w < walls_.size(); ++w) ref_wall_pos_[w] = dot(walls_[w].point, walls_[w].normal);

  // Broad phase: a platelet takes part in sphere-level work only if another platelet's bounding sphere
  // is within reach; the rest (most of them while settling) skip the sphere search entirely.
  const double plate_reach = 2 * t.bounding_radius + cut + skin;
  const Box& box = setup_.box;
  const Vec3 L = box.length();
  auto min_img = [&](Vec3 d) {
    return Vec3{min_image(d.x, box.periodic[0], L.x), min_image(d.y, box.periodic[1], L.y),
                min_image(d.z, box.periodic[2], L.z)};
  };
  plate_active_.assign(nP, 0);
  {
    CellIndex plates;
    plates.build(pos_, plate_reach, box);
    for (int p = 0; p < nP; ++p) {
      if (plate_active_[p]) continue;
      plates.for_each_near(pos_[p], [&](int q) {
        if (q != p && norm(min_img(pos_[p] - pos_[q])) < plate_reach) plate_active_[p] = plate_active_[q] = 1;
      });
    }
  }
  // Walls: platelets whose bounding sphere is within reach of the wall.
  wall_plates_.assign(walls_.size(), {});
  const double wall_reach = t.bounding_radius + cut + skin;
  for (size_t w = 0; w < walls_.size(); ++w) {
    const Wall& wl = walls_[w];
    for (int p = 0; p < nP; ++p) {
      Vec3 dir;
      const double sep = wall_separation(static_cast<int>(wl.type), wl.point, wl.normal, wl.radius, pos_[p], 0.0, dir);
      if (sep < wall_reach) wall_plates_[w].push_back(p);
    }
  }

  // Active spheres in Morton order of their cell.
  std::vector<Vec3> pts;
  std::vector<int> plate, tmpl;
  const int nt = t.count();
  for (int p = 0; p < nP; ++p) {
    if (!plate_active_[p]) continue;
    const Mat3 R = rotation_matrix(quat_[p]);
    for (int s = 0; s < nt; ++s) {
      pts.push_back(pos_[p] + R * t.offset[s]);
      plate.push_back(p);
      tmpl.push_back(s);
    }
  }
  const int nA = static_cast<int>(pts.size());
  const double sphere_reach = 2 * t.max_radius + cut + skin;
  CellIndex cells;
  cells.build(pts, sphere_reach, box);
  const auto& order = cells.order();
  std::vector<int> rank(nA);
  for (int a = 0; a < nA; ++a) rank[order[a]] = a;
  s_plate_.resize(nA); s_tmpl_.resize(nA); s_kind_.resize(nA); s_rad_.resize(nA);
  s_x_.resize(nA); s_y_.resize(nA); s_z_.resize(nA); s_ox_.resize(nA); s_oy_.resize(nA); s_oz_.resize(nA);
  for (int a = 0; a < nA; ++a) {
    const int o = order[a];
    s_plate_[a] = plate[o];
    s_tmpl_[a] = tmpl[o];
    s_kind_[a] = t.kind[tmpl[o]];
    s_rad_[a] = t.radius[tmpl[o]];
  }

  // Half list, built in parallel: each thread takes a contiguous range of sorted spheres.
  std::vector<std::vector<int>> part_nbr(threads_);
  std::vector<std::vector<long long>> part_count(threads_);
  nbr_start_.assign(nA + 1, 0);
#pragma omp parallel num_threads(threads_)
  {
    const int tid = omp_get_thread_num(), nth = omp_get_num_threads();
    const int a0 = static_cast<int>(static_cast<long long>(nA) * tid / nth);
    const int a1 = static_cast<int>(static_cast<long long>(nA) * (tid + 1) / nth);
    std::vector<int>& out = part_nbr[tid];
    std::vector<int> row;
    for (int a = a0; a < a1; ++a) {
      const int oa = order[a];
      row.clear();
      cells.for_each_near(pts[oa], [&](int ob) {
        const int b = rank[ob];
        if (b <= a || plate[ob] == plate[oa]) return;
        const double lim = t.radius[tmpl[oa]] + t.radius[tmpl[ob]] + cut + skin;
        const Vec3 d = min_img(pts[oa] - pts[ob]);
        if (dot(d, d) < lim * lim) row.push_back(b);
      });
      std::sort(row.begin(), row.end());
      out.insert(out.end(), row.begin(), row.end());
      nbr_start_[a + 1] = static_cast<long long>(row.size());
    }
  }
  for (int a = 0; a < nA; ++a) nbr_start_[a + 1] += nbr_start_[a];
  nbr_.resize(nbr_start_[nA]);
  {
    long long off = 0;
    for (auto& part : part_nbr) {
      std::copy(part.begin(), part.end(), nbr_.begin() + off);
      off += static_cast<long long>(part.size());
    }
  }
  acc_.assign(static_cast<size_t>(threads_) * nP * kAcc, 0.0);
}

void CpuBackend::update_sphere_positions() {
  const PlateletTemplate& t = setup_.tmpl;
  const int nA = static_cast<int>(s_plate_.size());
#pragma omp parallel for num_threads(threads_) schedule(static)
  for (int a = 0; a < nA; ++a) {
    const int p = s_plate_[a];
    const Vec3 o = rotate(quat_[p], t.offset[s_tmpl_[a]]);
    s_ox_[a] = o.x; s_oy_[a] = o.y; s_oz_[a] = o.z;
    s_x_[a] = pos_[p].x + o.x; s_y_[a] = pos_[p].y + o.y; s_z_[a] = pos_[p].z + o.z;
  }
}

void CpuBackend::evaluate(bool want_energy, double* energy_out) {
  double t0 = omp_get_wtime();
  const bool rb = needs_rebuild();
  double t1 = omp_get_wtime();
  times_.check += t1 - t0;
  if (rb) {
    rebuild();
    t0 = t1;
    t1 = omp_get_wtime();
    times_.rebuild += t1 - t0;
  }
  update_sphere_positions();
  double t2 = omp_get_wtime();
  times_.positions += t2 - t1;
  double t_pairs_end = t2;
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size());
  const int nA = static_cast<int>(s_plate_.size());
  const int nW = static_cast<int>(walls_.size());
  const LawShape shape = law_.shape;
  const double cut = shape.cutoff;
  const Box box = setup_.box;
  const Vec3 L = box.length();
  const bool periodic = box.any_periodic();
  std::fill(acc_.begin(), acc_.end(), 0.0);
  std::vector<double> wall_acc(static_cast<size_t>(threads_) * std::max(nW, 1) * 4, 0.0);
  long long inter = 0, wpairs = 0;
  double energy = 0;

  // Flattened (wall, platelet) work items.
  std::vector<std::pair<int, int>> wall_items;
  for (int w = 0; w < nW; ++w)
    for (int p : wall_plates_[w]) wall_items.emplace_back(w, p);
  const int nWI = static_cast<int>(wall_items.size());

#pragma omp parallel num_threads(threads_) reduction(+ : inter, wpairs, energy)
  {
    const int tid = omp_get_thread_num();
    double* A = acc_.data() + static_cast<size_t>(tid) * nP * kAcc;
    double* WA = wall_acc.data() + static_cast<size_t>(tid) * std::max(nW, 1) * 4;
#pragma omp for schedule(static)
    for (int a = 0; a < nA; ++a) {
      const double xa = s_x_[a], ya = s_y_[a], za = s_z_[a], ra = s_rad_[a];
      const int ka = s_kind_[a];
      double fx = 0, fy = 0, fz = 0, fs = 0;
      for (long long e = nbr_start_[a]; e < nbr_start_[a + 1]; ++e) {
        const int b = nbr_[e];
        double dx = xa - s_x_[b], dy = ya - s_y_[b], dz = za - s_z_[b];
        if (periodic) {
          dx = min_image(dx, box.periodic[0], L.x);
          dy = min_image(dy, box.periodic[1], L.y);
          dz = min_image(dz, box.periodic[2], L.z);
        }
        const double d2 = dx * dx + dy * dy + dz * dz;
        const double lim = ra + s_rad_[b] + cut;
        if (d2 >= lim * lim) continue;
        const double dist = std::sqrt(d2);
        const double r = dist - ra - s_rad_[b];
        const LawCoeffs& c = law_.cls[pair_class(ka, s_kind_[b])];
        const double f = law_force(c, shape, r);
        if (want_energy) energy += law_energy(c, shape, r);
        ++inter;
        const double s = f / dist;
        const double gx = s * dx, gy = s * dy, gz = s * dz;
        fx += gx; fy += gy; fz += gz; fs += std::fabs(f);
        // Reaction on b's platelet, with its lever arm.
        double* B = A + static_cast<size_t>(s_plate_[b]) * kAcc;
        B[0] -= gx; B[1] -= gy; B[2] -= gz;
        B[3] -= s_oy_[b] * gz - s_oz_[b] * gy;
        B[4] -= s_oz_[b] * gx - s_ox_[b] * gz;
        B[5] -= s_ox_[b] * gy - s_oy_[b] * gx;
        B[6] += std::fabs(f);
      }
      if (fs != 0.0) {
        double* P = A + static_cast<size_t>(s_plate_[a]) * kAcc;
        P[0] += fx; P[1] += fy; P[2] += fz;
        P[3] += s_oy_[a] * fz - s_oz_[a] * fy;
        P[4] += s_oz_[a] * fx - s_ox_[a] * fz;
        P[5] += s_ox_[a] * fy - s_oy_[a] * fx;
        P[6] += fs;
      }
    }
#pragma omp master
    t_pairs_end = omp_get_wtime();
#pragma omp for schedule(static)
    for (int i = 0; i < nWI; ++i) {
      const int w = wall_items[i].first, p = wall_items[i].second;
      const Wall& wl = walls_[w];
      const Mat3 R = rotation_matrix(quat_[p]);
      double* P = A + static_cast<size_t>(p) * kAcc;
      for (int s = 0; s < t.count(); ++s) {
        const Vec3 o = R * t.offset[s];
        Vec3 dir;
        const double r = wall_separation(static_cast<int>(wl.type), wl.point, wl.normal, wl.radius, pos_[p] + o,
                                         t.radius[s], dir);
        if (r >= cut) continue;
        const LawCoeffs& c = law_.cls[wall_class(t.kind[s])];
        const double f = law_force(c, shape, r);
        if (want_energy) energy += law_energy(c, shape, r);
        ++wpairs;
        const Vec3 g = f * dir;
        P[0] += g.x; P[1] += g.y; P[2] += g.z;
        const Vec3 tq = cross(o, g);
        P[3] += tq.x; P[4] += tq.y; P[5] += tq.z;
        P[6] += std::fabs(f);
        WA[w * 4 + 0] -= g.x; WA[w * 4 + 1] -= g.y; WA[w * 4 + 2] -= g.z; WA[w * 4 + 3] += f;
      }
    }
  }
  const double t3 = omp_get_wtime();
  times_.pairs += t_pairs_end - t2;
  times_.walls += t3 - t_pairs_end;
  // Sum the per-thread accumulators in thread order: deterministic for a fixed thread count.
#pragma omp parallel for num_threads(threads_) schedule(static)
  for (int p = 0; p < nP; ++p) {
    double v[kAcc] = {0, 0, 0, 0, 0, 0, 0};
    for (int th = 0; th < threads_; ++th) {
      const double* A = acc_.data() + (static_cast<size_t>(th) * nP + p) * kAcc;
      for (int k = 0; k < kAcc; ++k) v[k] += A[k];
    }
    force_[p] = {v[0], v[1], v[2]};
    torque_[p] = {v[3], v[4], v[5]};
    contact_sum_[p] = v[6];
  }
  for (int w = 0; w < nW; ++w) {
    Vec3 f{0, 0, 0};
    double fn = 0;
    for (int th = 0; th < threads_; ++th) {
      const double* WA = wall_acc.data() + static_cast<size_t>(th) * nW * 4;
      f += Vec3{WA[w * 4], WA[w * 4 + 1], WA[w * 4 + 2]};
      fn += WA[w * 4 + 3];
    }
    wall_force_[w] = f;
    wall_normal_[w] = fn;
  }
  times_.reduce += omp_get_wtime() - t3;
  interacting_ = inter;
  wall_pairs_ = wpairs;
  if (energy_out) *energy_out = energy;
  forces_valid_ = true;
}

void CpuBackend::compute_forces() { evaluate(false, nullptr); }

double CpuBackend::potential_energy() {
  double e = 0;
  evaluate(true, &e);
  return e;
}

void CpuBackend::advance(int n_steps, const Dynamics& dyn) {
  if (!(dyn.dt > 0)) throw std::invalid_argument("advance: time step must be positive");
  if (!forces_valid_) compute_forces();
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size());
  const double h = 0.5 * dyn.dt;
  for (auto& f : wall_force_sum_) f = {0, 0, 0};
  for (auto& f : wall_normal_sum_) f = 0;
  wall_force_samples_ = 0;
  for (int step = 0; step < n_steps; ++step) {
    double t0 = omp_get_wtime();
#pragma omp parallel for num_threads(threads_) schedule(static)
    for (int p = 0; p < nP; ++p) {
      kick(vel_[p], angmom_[p], quat_[p], force_[p], torque_[p], t.mass, t.inertia, dyn.gravity, dyn.damping, h);
      drift(pos_[p], quat_[p], angmom_[p], vel_[p], t.inertia, dyn.dt);
    }
    for (auto& w : walls_)
      if (w.type == WallType::Plane && w.speed != 0.0) w.point += (w.speed * dyn.dt) * w.normal;
    times_.integrate += omp_get_wtime() - t0;
    compute_forces();
    t0 = omp_get_wtime();
#pragma omp parallel for num_threads(threads_) schedule(static)
    for (int p = 0; p < nP; ++p)
      kick(vel_[p], angmom_[p], quat_[p], force_[p], torque_[p], t.mass, t.inertia, dyn.gravity, dyn.damping, h);
    times_.integrate += omp_get_wtime() - t0;
    for (size_t w = 0; w < walls_.size(); ++w) {
      wall_force_sum_[w] += wall_force_[w];
      wall_normal_sum_[w] += wall_normal_[w];
    }
    ++wall_force_samples_;
    ++steps_;
  }
  last_gravity_ = dyn.gravity;
}

std::size_t CpuBackend::memory_bytes() const {
  auto b = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  std::size_t n = b(pos_) + b(vel_) + b(angmom_) + b(force_) + b(torque_) + b(quat_) + b(id_) + b(contact_sum_) +
                  b(ref_pos_) + b(ref_quat_) + b(s_plate_) + b(s_tmpl_) + b(s_kind_) + b(s_rad_) + b(s_x_) + b(s_y_) +
                  b(s_z_) + b(s_ox_) + b(s_oy_) + b(s_oz_) + b(nbr_start_) + b(nbr_) + b(plate_active_) + b(acc_);
  for (const auto& w : wall_plates_) n += b(w);
  return n;
}

void CpuBackend::scale_velocities(double factor) {
  for (auto& v : vel_) v = factor * v;
  for (auto& l : angmom_) l = factor * l;
}

StepReport CpuBackend::report() {
  if (!forces_valid_) compute_forces();
  const PlateletTemplate& t = setup_.tmpl;
  StepReport r;
  r.steps_done = steps_;
  for (size_t p = 0; p < pos_.size(); ++p) {
    r.kinetic_energy += kinetic_energy(vel_[p], angmom_[p], t.mass, t.inertia);
    r.max_speed = std::max(r.max_speed, norm(vel_[p]));
    r.sum_net_force += norm(force_[p] + t.mass * last_gravity_);
    r.sum_contact_force += contact_sum_[p];
  }
  r.interacting_pairs = interacting_;
  r.wall_pairs = wall_pairs_;
  r.list_pairs = static_cast<long long>(nbr_.size());
  for (auto a : plate_active_) r.active_platelets += a;
  r.rebuilds = rebuilds_;
  r.wall_force = wall_force_;
  r.wall_normal = wall_normal_;
  r.wall_force_mean.resize(walls_.size());
  r.wall_normal_mean.resize(walls_.size());
  for (size_t w = 0; w < walls_.size(); ++w) {
    r.wall_force_mean[w] = wall_force_samples_ ? (1.0 / wall_force_samples_) * wall_force_sum_[w] : wall_force_[w];
    r.wall_normal_mean[w] = wall_force_samples_ ? wall_normal_sum_[w] / wall_force_samples_ : wall_normal_[w];
  }
  return r;
}

}  // namespace claydem::cpu

namespace claydem {
std::unique_ptr<Backend> make_cpu_backend() { return std::make_unique<cpu::CpuBackend>(); }
}  // namespace claydem
