#include "checkpoint.hpp"

#include <cstring>
#include <fstream>
#include <sstream>

#include "config_io.hpp"

namespace claydem {

namespace {

constexpr char kMagic[8] = {'C', 'L', 'A', 'Y', 'C', 'K', 'P', '1'};
constexpr std::uint32_t kVersion = 1;

class Writer {
 public:
  template <class T>
  void pod(const T& v) {
    static_assert(std::is_trivially_copyable<T>::value, "pod");
    out_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  void str(const std::string& s) {
    pod<std::uint64_t>(s.size());
    out_.append(s);
  }
  template <class T>
  void vec(const std::vector<T>& v) {
    pod<std::uint64_t>(v.size());
    if (!v.empty()) out_.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
  }
  std::string& bytes() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  Reader(const std::string& b, size_t begin, size_t end, std::string where) : b_(b), p_(begin), end_(end), where_(std::move(where)) {}
  template <class T>
  T pod() {
    need(sizeof(T));
    T v;
    std::memcpy(&v, b_.data() + p_, sizeof(T));
    p_ += sizeof(T);
    return v;
  }
  std::string str() {
    const auto n = pod<std::uint64_t>();
    need(n);
    std::string s = b_.substr(p_, n);
    p_ += n;
    return s;
  }
  template <class T>
  std::vector<T> vec() {
    const auto n = pod<std::uint64_t>();
    if (n > (end_ - p_) / sizeof(T)) fail();
    std::vector<T> v(n);
    if (n) std::memcpy(v.data(), b_.data() + p_, n * sizeof(T));
    p_ += n * sizeof(T);
    return v;
  }
  bool done() const { return p_ == end_; }

 private:
  void need(size_t n) const {
    if (n > end_ - p_) fail();
  }
  [[noreturn]] void fail() const {
    throw CheckpointError(where_ + ": checkpoint is damaged (a record runs past the end of its payload)");
  }
  const std::string& b_;
  size_t p_, end_;
  std::string where_;
};

void put_result(Writer& w, const StageResult& r) {
  w.str(r.name);
  w.str(r.type);
  w.pod(r.target);
  w.pod<std::uint8_t>(r.criterion_met);
  w.pod(r.steps);
  w.pod(r.sim_time);
  w.pod(r.wall_seconds);
  w.pod(r.sigma_top);
  w.pod(r.void_ratio);
}
StageResult get_result(Reader& r) {
  StageResult s;
  s.name = r.str();
  s.type = r.str();
  s.target = r.pod<double>();
  s.criterion_met = r.pod<std::uint8_t>() != 0;
  s.steps = r.pod<long long>();
  s.sim_time = r.pod<double>();
  s.wall_seconds = r.pod<double>();
  s.sigma_top = r.pod<double>();
  s.void_ratio = r.pod<double>();
  return s;
}

}  // namespace

std::uint64_t fnv1a64(const void* data, size_t n, std::uint64_t h) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 1099511628211ULL;
  }
  return h;
}

std::uint64_t hash_text(const std::string& s) { return fnv1a64(s.data(), s.size()); }

std::uint64_t hash_template(const PlateletTemplate& t) {
  std::uint64_t h = fnv1a64(t.offset.data(), t.offset.size() * sizeof(Vec3));
  h = fnv1a64(t.radius.data(), t.radius.size() * sizeof(double), h);
  h = fnv1a64(t.kind.data(), t.kind.size(), h);
  h = fnv1a64(&t.mass, sizeof(double), h);
  h = fnv1a64(&t.inertia, sizeof(Vec3), h);
  return h;
}

std::string encode_checkpoint(const Checkpoint& c) {
  Writer w;
  w.pod(c.case_hash);
  w.pod(c.template_hash);
  w.str(c.case_name);
  w.pod<std::int32_t>(c.threads);
  w.str(c.backend);
  const RunProgress& p = c.progress;
  w.pod(p.step);
  w.pod(p.time);
  w.pod<std::int32_t>(p.stage);
  w.pod<std::uint8_t>(p.stage_started);
  w.pod<std::int32_t>(p.target);
  w.pod(p.stage_step0);
  w.pod(p.target_step0);
  w.pod(p.stage_time0);
  w.pod(p.target_time0);
  w.pod(p.stage_wall);
  w.pod(p.target_wall);
  w.pod<std::int32_t>(p.calm_checks);
  w.pod(p.servo_speed);
  w.pod(p.servo_stiffness);
  w.pod(p.servo_vmax);
  w.pod(p.servo_ks);
  w.pod(p.servo_z_prev);
  w.pod(p.servo_sigma_prev);
  w.pod(p.last_sigma);
  w.pod(p.last_series_time);
  w.pod(p.last_snapshot_time);
  w.pod<std::int32_t>(p.snapshot_count);
  w.pod(p.series_rows);
  w.pod(p.rebuilds);
  w.pod(p.max_settle_ke);
  w.pod(p.max_inertial);
  w.pod(p.max_inertial_sigma);
  w.pod<std::uint64_t>(p.results.size());
  for (const auto& r : p.results) put_result(w, r);
  const PlateletState& s = c.state;
  w.vec(s.id);
  w.vec(s.pos);
  w.vec(s.quat);
  w.vec(s.vel);
  w.vec(s.angmom);
  w.pod<std::uint64_t>(c.walls.size());
  for (const auto& wl : c.walls) {
    w.str(wl.name);
    w.pod<std::int32_t>(static_cast<int>(wl.type));
    w.pod(wl.point);
    w.pod(wl.normal);
    w.pod(wl.radius);
    w.pod(wl.speed);
  }
  const std::string payload = std::move(w.bytes());
  std::string out(kMagic, sizeof(kMagic));
  Writer h;
  h.pod(kVersion);
  h.pod<std::uint64_t>(payload.size());
  out += h.bytes();
  out += payload;
  const std::uint64_t sum = fnv1a64(payload.data(), payload.size());
  out.append(reinterpret_cast<const char*>(&sum), sizeof(sum));
  return out;
}

Checkpoint decode_checkpoint(const std::string& b, const std::string& where) {
  const size_t head = sizeof(kMagic) + sizeof(std::uint32_t) + sizeof(std::uint64_t);
  if (b.size() < head + sizeof(std::uint64_t))
    throw CheckpointError(where + ": not a claydem checkpoint (only " + std::to_string(b.size()) + " bytes)");
  if (std::memcmp(b.data(), kMagic, sizeof(kMagic)) != 0)
    throw CheckpointError(where + ": not a claydem checkpoint (wrong magic bytes)");
  std::uint32_t version;
  std::uint64_t n;
  std::memcpy(&version, b.data() + sizeof(kMagic), sizeof(version));
  std::memcpy(&n, b.data() + sizeof(kMagic) + sizeof(version), sizeof(n));
  if (version != kVersion)
    throw CheckpointError(where + ": checkpoint format version " + std::to_string(version) + ", this claydem reads " +
                          std::to_string(kVersion));
  if (b.size() != head + n + sizeof(std::uint64_t))
    throw CheckpointError(where + ": checkpoint is truncated or damaged (" + std::to_string(b.size()) + " bytes, header says " +
                          std::to_string(head + n + sizeof(std::uint64_t)) + ")");
  std::uint64_t sum;
  std::memcpy(&sum, b.data() + head + n, sizeof(sum));
  if (sum != fnv1a64(b.data() + head, n))
    throw CheckpointError(where + ": checkpoint is damaged (checksum mismatch)");
  Reader r(b, head, head + n, where);
  Checkpoint c;
  c.case_hash = r.pod<std::uint64_t>();
  c.template_hash = r.pod<std::uint64_t>();
  c.case_name = r.str();
  c.threads = r.pod<std::int32_t>();
  c.backend = r.str();
  RunProgress& p = c.progress;
  p.step = r.pod<long long>();
  p.time = r.pod<double>();
  p.stage = r.pod<std::int32_t>();
  p.stage_started = r.pod<std::uint8_t>() != 0;
  p.target = r.pod<std::int32_t>();
  p.stage_step0 = r.pod<long long>();
  p.target_step0 = r.pod<long long>();
  p.stage_time0 = r.pod<double>();
  p.target_time0 = r.pod<double>();
  p.stage_wall = r.pod<double>();
  p.target_wall = r.pod<double>();
  p.calm_checks = r.pod<std::int32_t>();
  p.servo_speed = r.pod<double>();
  p.servo_stiffness = r.pod<double>();
  p.servo_vmax = r.pod<double>();
  p.servo_ks = r.pod<double>();
  p.servo_z_prev = r.pod<double>();
  p.servo_sigma_prev = r.pod<double>();
  p.last_sigma = r.pod<double>();
  p.last_series_time = r.pod<double>();
  p.last_snapshot_time = r.pod<double>();
  p.snapshot_count = r.pod<std::int32_t>();
  p.series_rows = r.pod<long long>();
  p.rebuilds = r.pod<long long>();
  p.max_settle_ke = r.pod<double>();
  p.max_inertial = r.pod<double>();
  p.max_inertial_sigma = r.pod<double>();
  const auto nr = r.pod<std::uint64_t>();
  if (nr > 1000000) throw CheckpointError(where + ": checkpoint is damaged (stage result count)");
  for (std::uint64_t i = 0; i < nr; ++i) p.results.push_back(get_result(r));
  PlateletState& s = c.state;
  s.id = r.vec<int>();
  s.pos = r.vec<Vec3>();
  s.quat = r.vec<Quat>();
  s.vel = r.vec<Vec3>();
  s.angmom = r.vec<Vec3>();
  const size_t np = s.id.size();
  if (s.pos.size() != np || s.quat.size() != np || s.vel.size() != np || s.angmom.size() != np)
    throw CheckpointError(where + ": checkpoint is damaged (platelet arrays differ in length)");
  s.force.assign(np, {0, 0, 0});
  s.torque.assign(np, {0, 0, 0});
  const auto nw = r.pod<std::uint64_t>();
  if (nw > 10000) throw CheckpointError(where + ": checkpoint is damaged (wall count)");
  for (std::uint64_t i = 0; i < nw; ++i) {
    Wall w;
    w.name = r.str();
    w.type = static_cast<WallType>(r.pod<std::int32_t>());
    w.point = r.pod<Vec3>();
    w.normal = r.pod<Vec3>();
    w.radius = r.pod<double>();
    w.speed = r.pod<double>();
    c.walls.push_back(w);
  }
  if (!r.done()) throw CheckpointError(where + ": checkpoint is damaged (trailing bytes in the payload)");
  return c;
}

void write_checkpoint(const std::string& path, const Checkpoint& c) { write_file_atomic(path, encode_checkpoint(c)); }

Checkpoint read_checkpoint(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw CheckpointError(path + ": no checkpoint to resume from (cannot open it)");
  std::stringstream ss;
  ss << in.rdbuf();
  return decode_checkpoint(ss.str(), path);
}

}  // namespace claydem
