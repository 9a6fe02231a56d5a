// The CPU backend's interface: set-up, state transfer, reports. The work is in neighbours.cpp (lists),
// pair_forces.cpp (forces) and integrate.cpp (time stepping).
#include "cpu_backend.hpp"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <stdexcept>

namespace claydem::cpu {

const char* to_string(Simd s) { return s == Simd::Avx512 ? "avx512" : (s == Simd::Avx2 ? "avx2" : "none"); }

CpuBackend::CpuBackend(const BackendOptions& o) {
  const std::string simd = o.mode("cpu", "simd", "auto"), prune = o.mode("cpu", "prune", "true");
  if (simd != "auto" && simd != "avx2" && simd != "none")
    throw std::invalid_argument("backend.cpu.simd must be auto, avx2 or none, got '" + simd + "'");
  if (prune != "true" && prune != "false")
    throw std::invalid_argument("backend.cpu.prune must be true or false, got '" + prune + "'");
  if (o.law != "auto" && o.law != "general")
    throw std::invalid_argument("backend.law must be auto or general, got '" + o.law + "'");
  const Simd cap = simd == "none" ? Simd::None : (simd == "avx2" ? Simd::Avx2 : Simd::Avx512);
  const Simd has = cpu_has_avx512() ? Simd::Avx512 : (cpu_has_avx2() ? Simd::Avx2 : Simd::None);
  simd_ = static_cast<Simd>(std::min(static_cast<int>(cap), static_cast<int>(has)));
  pruning_ = prune == "true";
  general_law_ = o.law == "general";
}

std::string CpuBackend::name() const {
  const LawForm f = law_form_used();
  const char* law = f == LawForm::General ? "general" : (f == LawForm::Fixed65 ? "fixed65" : "fixed65+logistic");
  return std::string("cpu (") + to_string(simd_) + ", " + (pruning_ ? "prune" : "no prune") + ", law " + law + ")";
}

void CpuBackend::initialize(const BackendSetup& setup, const PlateletState& state) {
  setup_ = setup;
  law_ = setup.law;
  walls_ = setup.walls;
  threads_ = setup.threads > 0 ? setup.threads : omp_get_max_threads();
  steps_ = rebuilds_ = prunes_done_ = 0;
  pairs_.clear();
  times_ = PhaseTimes{};
  const PlateletTemplate& t = setup_.tmpl;
  if (t.count() > std::numeric_limits<std::uint16_t>::max())
    throw std::invalid_argument("CPU backend: the template has more than 65535 spheres");
  tmpl_zc_ = tmpl_rhoc_ = 0;
  for (const Vec3& o : t.offset) {  // all variants
    tmpl_zc_ = std::max(tmpl_zc_, std::fabs(o.z));
    tmpl_rhoc_ = std::max(tmpl_rhoc_, std::hypot(o.x, o.y));
  }
  const int nt = t.count();
  tmpl4_.resize(t.offset.size());
  for (size_t k = 0; k < t.offset.size(); ++k) {
    const int s = static_cast<int>(k % nt);
    tmpl4_[k] = {t.offset[k].x, t.offset[k].y, t.offset[k].z, t.kind[s] == kEdge ? -t.radius[s] : t.radius[s]};
  }
  build_template_grids();
  upload(state);
}

void CpuBackend::upload(const PlateletState& s) {
  pos_ = s.pos; vel_ = s.vel; angmom_ = s.angmom; quat_ = s.quat; id_ = s.id;
  const int n = s.count();
  offset_base_.resize(n);
  for (int p = 0; p < n; ++p)
    offset_base_[p] = template_variant(id_[p], setup_.tmpl.variants) * setup_.tmpl.count();
  force_.assign(n, {0, 0, 0});
  torque_.assign(n, {0, 0, 0});
  contact_sum_.assign(n, 0);
  rot_.resize(n);
  for (int p = 0; p < n; ++p) rot_[p] = rotation_matrix(quat_[p]);
  wall_force_.assign(walls_.size(), {0, 0, 0});
  wall_force_sum_.assign(walls_.size(), {0, 0, 0});
  wall_normal_.assign(walls_.size(), 0.0);
  wall_normal_sum_.assign(walls_.size(), 0.0);
  wall_force_samples_ = 0;
  acc_.assign(static_cast<size_t>(threads_) * n * 7, 0.0);
  wall_acc_.assign(static_cast<size_t>(threads_) * std::max<size_t>(walls_.size(), 1) * 4, 0.0);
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
  const bool moved = !same_wall_geometry(walls, walls_);
  walls_ = walls;
  if (moved) forces_valid_ = false;  // a speed alone (the servo's every period) changes no force
}

void CpuBackend::reset_guards() {
  guard_clamped_ = 0;
  guard_nonfinite_ = false;
}

void CpuBackend::compute_forces() {
  reset_guards();
  evaluate(false, nullptr);
}

double CpuBackend::potential_energy() {
  double e = 0;
  evaluate(true, &e);
  return e;
}

void CpuBackend::scale_velocities(double factor) {
  for (auto& v : vel_) v = factor * v;
  for (auto& l : angmom_) l = factor * l;
}

long long CpuBackend::pairs_with_entries() const {
  long long n = 0;
  for (const auto& pp : pairs_) n += pp.n_outer > 0;
  return n;
}

long long CpuBackend::pruned_pairs() const {
  long long n = 0;
  for (const auto& pp : pairs_) n += pruning_ ? pp.n_pruned : pp.n_outer;
  return n;
}

long long CpuBackend::prunes() const {
  long long n = prunes_done_;
  for (const auto& pp : pairs_) n += pp.prunes;
  return n;
}

std::size_t CpuBackend::memory_bytes() const {
  auto b = [](const auto& v) { return v.capacity() * sizeof(v[0]); };
  std::size_t grids = 0;
  for (const auto& g : grid_) grids += b(g.start) + b(g.sphere);
  return b(pos_) + b(vel_) + b(angmom_) + b(force_) + b(torque_) + b(quat_) + b(rot_) + b(id_) + b(offset_base_) +
         b(contact_sum_) + b(ref_pos_) + b(ref_quat_) + b(tmpl4_) + grids + b(pairs_) + b(pose_) + b(rel_q_) +
         b(ent_a_) + b(ent_b_) + b(prn_a_) + b(prn_b_) + b(pair_split_) + b(wall_items_) + b(wall_threshold_) +
         b(plate_active_) + b(acc_) + b(wall_acc_);
}

std::size_t CpuBackend::step_bytes() const {
  const std::size_t nP = pos_.size();
  // Platelet state read and written by the kicks and drifts, rotation matrices, reference poses of the checks.
  std::size_t bytes = nP * (4 * sizeof(Vec3) + sizeof(Quat) + sizeof(Mat3) + sizeof(Vec3) + sizeof(Quat) + sizeof(int));
  bytes += pairs_.size() * (sizeof(PlatePair) + sizeof(RelPose) + sizeof(Quat));
  bytes += static_cast<std::size_t>(pruned_pairs()) * 2 * sizeof(std::uint16_t);
  bytes += acc_.size() * sizeof(double) + wall_items_.size() * sizeof(WallItem) + wall_threshold_.size() * sizeof(double);
  // Template records of the variants in use (read once from memory, then from cache).
  const int variants = std::min<int>(setup_.tmpl.variants, static_cast<int>(std::max<std::size_t>(nP, 1)));
  bytes += static_cast<std::size_t>(variants) * setup_.tmpl.count() * sizeof(Sphere4);
  return bytes;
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
    r.max_contact_sum = std::max(r.max_contact_sum, contact_sum_[p]);
  }
  r.interacting_pairs = interacting_;
  r.wall_pairs = wall_pairs_;
  r.list_pairs = static_cast<long long>(ent_a_.size());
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
  // Guards. The CPU accumulates in double precision, with no fixed-point range to leave: sum_out_of_range stays
  // false (a sum that overflows double is a non-finite force and sets nonfinite).
  r.clamped_pairs = guard_clamped_;
  r.nonfinite = guard_nonfinite_;
  r.sum_out_of_range = false;
  return r;
}

std::string CpuBackend::time_ledger() const {
  const PhaseTimes& t = times_;
  const double total = t.check + t.rebuild + t.positions + t.pairs + t.walls + t.reduce + t.integrate;
  std::string out;
  auto line = [&](const char* what, double sec) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "  %-34s %10.3f s  %5.1f%%\n", what, sec, total > 0 ? 100 * sec / total : 0.0);
    out += buf;
  };
  char head[160];
  std::snprintf(head, sizeof head, "  %lld steps, %lld rebuilds (one per %.0f steps), %lld per-pair prunes\n", steps_,
                rebuilds_, rebuilds_ ? static_cast<double>(steps_) / rebuilds_ : 0.0, prunes());
  out += head;
  line("rebuild decision", t.check);
  line("rebuilds (broad + narrow phase)", t.rebuild);
  line("poses", t.positions);
  line("pair forces (with prunes)", t.pairs);
  line("wall forces", t.walls);
  line("reduction", t.reduce);
  line("integration", t.integrate);
  return out;
}

}  // namespace claydem::cpu

namespace claydem::cpu {

std::unique_ptr<Backend> make_backend(const BackendOptions& options) { return std::make_unique<CpuBackend>(options); }

CpuStats stats(const Backend& b) {
  const auto* c = dynamic_cast<const CpuBackend*>(&b);
  if (!c) throw std::invalid_argument("cpu::stats: not a CPU backend");
  CpuStats s;
  s.times = c->phase_times();
  s.candidate_pairs = c->candidate_pairs();
  s.pairs_with_entries = c->pairs_with_entries();
  s.loop_entries = c->pruned_pairs();
  s.prunes = c->prunes();
  s.step_bytes = c->step_bytes();
  s.memory_bytes = c->memory_bytes();
  s.simd = to_string(c->simd());
  return s;
}

void reset_stats(Backend& b) {
  auto* c = dynamic_cast<CpuBackend*>(&b);
  if (!c) throw std::invalid_argument("cpu::reset_stats: not a CPU backend");
  c->reset_phase_times();
}

}  // namespace claydem::cpu

namespace claydem {
std::unique_ptr<Backend> make_cpu_backend() { return std::make_unique<cpu::CpuBackend>(); }
std::unique_ptr<Backend> make_cpu_backend(const BackendOptions& options) { return cpu::make_backend(options); }
}  // namespace claydem
