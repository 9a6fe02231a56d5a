#include "checkpoint.hpp"

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <sstream>
#include <type_traits>

#include <toml++/toml.h>

#include "case.hpp"
#include "config_io.hpp"

namespace claydem {

namespace {

constexpr char kMagic[8] = {'C', 'L', 'A', 'Y', 'C', 'K', 'P', '1'};
constexpr std::uint32_t kVersion = kCheckpointFormatVersion;
constexpr std::uint32_t kOldestReadableVersion = 2;  // 2: before the servo's stress filter (session 9)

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
  // The symmetric field interface (see the *_fields templates below): io() a field as its own type, as<S>()
  // stored as S.
  template <class T>
  void io(const T& v) { pod(v); }
  void io(const std::string& v) { str(v); }
  template <class S, class T>
  void as(const T& v) { pod<S>(static_cast<S>(v)); }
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
  size_t remaining() const { return end_ - p_; }
  template <class T>
  void io(T& v) { v = pod<T>(); }
  void io(std::string& v) { v = str(); }
  template <class S, class T>
  void as(T& v) {
    const S raw = pod<S>();
    if constexpr (std::is_same<T, bool>::value)
      if (raw != 0 && raw != 1) fail("a flag is neither 0 nor 1");
    v = static_cast<T>(raw);
  }

 private:
  void need(size_t n) const {
    if (n > end_ - p_) fail();
  }
  [[noreturn]] void fail(const char* why = "a record runs past the end of its payload") const {
    throw CheckpointError(where_ + ": checkpoint is damaged (" + why + ")");
  }
  const std::string& b_;
  size_t p_, end_;
  std::string where_;
};

// Each record's fields, once, in file order; IO is Writer (encode) or Reader (decode).
template <class IO>
void result_fields(IO& a, StageResult& r) {
  a.io(r.name);
  a.io(r.type);
  a.io(r.target);
  a.template as<std::uint8_t>(r.criterion_met);
  a.io(r.steps);
  a.io(r.sim_time);
  a.io(r.wall_seconds);
  a.io(r.sigma_top);
  a.io(r.void_ratio);
}

// version: the file's format version (2 lacks the servo's filtered stress; read as none, so the filter restarts).
template <class IO>
void progress_fields(IO& a, RunProgress& p, std::uint32_t version) {
  a.io(p.step);
  a.io(p.time);
  a.template as<std::int32_t>(p.stage);
  a.template as<std::uint8_t>(p.stage_started);
  a.template as<std::int32_t>(p.target);
  a.io(p.stage_step0);
  a.io(p.target_step0);
  a.io(p.stage_time0);
  a.io(p.target_time0);
  a.io(p.stage_wall);
  a.io(p.target_wall);
  a.template as<std::int32_t>(p.calm_checks);
  a.io(p.servo.speed);
  a.io(p.servo.stiffness);
  a.io(p.servo.vmax);
  a.io(p.servo.ks);
  a.io(p.servo.z_prev);
  a.io(p.servo.sigma_prev);
  if (version >= 3) a.io(p.servo.sigma_filtered);
  a.io(p.last_sigma);
  a.io(p.last_series_time);
  a.io(p.last_snapshot_time);
  a.template as<std::int32_t>(p.snapshot_count);
  a.io(p.series_rows);
  a.io(p.rebuilds);
  a.io(p.max_settle_ke);
  a.io(p.max_inertial);
  a.io(p.max_inertial_sigma);
}

template <class IO>
void wall_fields(IO& a, Wall& w) {
  a.io(w.name);
  a.template as<std::int32_t>(w.type);
  a.io(w.point);
  a.io(w.normal);
  a.io(w.radius);
  a.io(w.speed);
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
  RunProgress p = c.progress;  // the field templates take non-const references; the Writer only reads them
  progress_fields(w, p, kVersion);
  w.pod<std::uint64_t>(p.results.size());
  for (StageResult r : p.results) result_fields(w, r);
  const PlateletState& s = c.state;
  w.vec(s.id);
  w.vec(s.pos);
  w.vec(s.quat);
  w.vec(s.vel);
  w.vec(s.angmom);
  w.pod<std::uint64_t>(c.walls.size());
  for (Wall wl : c.walls) wall_fields(w, wl);
  for (int a = 0; a < 3; ++a) w.pod<std::uint8_t>(c.box.periodic[a] ? 1 : 0);
  w.pod(c.box.lo);
  w.pod(c.box.hi);
  w.str(c.case_text);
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
  if (version < kOldestReadableVersion || version > kVersion)
    throw CheckpointError(where + ": checkpoint format version " + std::to_string(version) + ", this claydem reads " +
                          std::to_string(kOldestReadableVersion) + " to " + std::to_string(kVersion));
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
  progress_fields(r, p, version);
  // Counts are checked against the bytes left (a record's smallest size) before anything is allocated, so a
  // damaged count cannot make the reader allocate more than the file holds (found by fuzz/fuzz_checkpoint).
  constexpr size_t kMinResultBytes = 2 * 8 + 8 + 1 + 8 + 4 * 8, kMinWallBytes = 8 + 4 + 2 * 24 + 2 * 8;
  const auto nr = r.pod<std::uint64_t>();
  if (nr > r.remaining() / kMinResultBytes) throw CheckpointError(where + ": checkpoint is damaged (stage result count)");
  p.results.resize(nr);
  for (auto& res : p.results) result_fields(r, res);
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
  if (nw > r.remaining() / kMinWallBytes) throw CheckpointError(where + ": checkpoint is damaged (wall count)");
  c.walls.resize(nw);
  for (auto& w : c.walls) {
    wall_fields(r, w);
    if (w.type != WallType::Plane && w.type != WallType::CylinderInside)
      throw CheckpointError(where + ": checkpoint is damaged (wall type)");
  }
  for (int a = 0; a < 3; ++a) r.as<std::uint8_t>(c.box.periodic[a]);
  c.box.lo = r.pod<Vec3>();
  c.box.hi = r.pod<Vec3>();
  c.case_text = r.str();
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

int started_stages(const RunProgress& p) { return p.stage + (p.stage_started ? 1 : 0); }

namespace {

// Keys that shape only what is written (cadences, warnings, the default run directory), not the trajectory.
bool output_only(const std::string& key) {
  static const char* const exact[] = {"run.name", "output.series_interval", "output.snapshot_interval",
                                      "output.progress_seconds", "output.xdmf_spheres", "checkpoint.interval_seconds",
                                      "fidelity.impact_barrier_ratio", "fidelity.inertial_number", "fidelity.barriers"};
  for (const char* e : exact)
    if (key == e) return true;
  return key == "analysis" || key.rfind("analysis.", 0) == 0;
}

// Leaves of a resolved case as dotted key -> value text; arrays of tables by index (stages.1.tolerance).
void flatten(const toml::node& n, const std::string& path, std::map<std::string, std::string>& out) {
  if (const toml::table* t = n.as_table()) {
    for (const auto& [k, v] : *t) flatten(v, path.empty() ? std::string(k.str()) : path + "." + std::string(k.str()), out);
    return;
  }
  if (const toml::array* a = n.as_array(); a && !a->empty() && a->is_array_of_tables()) {
    for (size_t i = 0; i < a->size(); ++i) flatten((*a)[i], path + "." + std::to_string(i), out);
    return;
  }
  if (const auto* str = n.as_string()) {
    out[path] = "\"" + str->get() + "\"";
    return;
  }
  std::ostringstream os;
  n.visit([&](const auto& v) { os << v; });
  out[path] = os.str();
}

std::map<std::string, std::string> flat_case(const std::string& text, const char* which) {
  toml::table t;
  try {
    t = toml::parse(text);
  } catch (const toml::parse_error& e) {
    throw CheckpointError(std::string("the ") + which + " resolved case does not parse: " + std::string(e.description()));
  }
  std::map<std::string, std::string> out;
  flatten(t, "", out);
  return out;
}

// -1 for keys outside [[stages]], else the stage index of "stages.<i>...".
int stage_of(const std::string& key) {
  if (key.rfind("stages.", 0) != 0) return -1;
  return std::atoi(key.c_str() + 7);
}

size_t stage_count(const std::map<std::string, std::string>& flat) {
  size_t n = 0;
  for (const auto& [k, v] : flat)
    if (const int s = stage_of(k); s >= 0) n = std::max(n, static_cast<size_t>(s) + 1);
  return n;
}

// A case's file keys (kCaseFileKeys) are resolved against the case file's folder, so one case named as
// cases/x.toml and as /abs/cases/x.toml holds two spellings of the same file: compare those by the file they name.
bool same_file(const std::string& key, const std::string& a, const std::string& b) {
  if (std::find(kCaseFileKeys.begin(), kCaseFileKeys.end(), key) == kCaseFileKeys.end()) return false;
  if (a.size() < 2 || b.size() < 2 || a.front() != '"' || b.front() != '"') return false;
  std::error_code ea, eb;
  const auto pa = std::filesystem::weakly_canonical(a.substr(1, a.size() - 2), ea);  // relative: to the cwd
  const auto pb = std::filesystem::weakly_canonical(b.substr(1, b.size() - 2), eb);
  return !ea && !eb && pa == pb;
}

// "key: old -> new" for every leaf that differs, outside output-only keys unless `outputs`, and in the stages
// below `fixed_stages` only.
std::vector<std::string> differences(const std::map<std::string, std::string>& a, const std::map<std::string, std::string>& b,
                                     int fixed_stages, bool outputs) {
  std::map<std::string, std::pair<std::string, std::string>> diff;
  auto consider = [&](const std::string& key) {
    if (!outputs && output_only(key)) return;
    if (!outputs && key.rfind("backend.", 0) == 0) return;  // how it is computed: a run may resume on another backend
    if (stage_of(key) >= fixed_stages) return;
    const auto ia = a.find(key), ib = b.find(key);
    const std::string va = ia == a.end() ? "(absent)" : ia->second, vb = ib == b.end() ? "(absent)" : ib->second;
    if (va != vb && !same_file(key, va, vb)) diff[key] = {va, vb};
  };
  for (const auto& [k, v] : a) consider(k);
  for (const auto& [k, v] : b) consider(k);
  std::vector<std::string> out;
  for (const auto& [k, v] : diff) {
    std::string line = k + ": " + v.first + " -> " + v.second;
    if (const int s = stage_of(k); s >= 0) {
      const auto name = a.find("stages." + std::to_string(s) + ".name");
      if (name != a.end()) line += " (stage #" + std::to_string(s + 1) + " " + name->second.substr(1, name->second.size() - 2) + ")";
    }
    out.push_back(line);
  }
  return out;
}

}  // namespace

std::vector<std::string> resume_conflicts(const std::string& written, const std::string& given, int fixed_stages) {
  const auto a = flat_case(written, "checkpoint's"), b = flat_case(given, "given");
  std::vector<std::string> out;
  const size_t nb = stage_count(b);
  if (nb < static_cast<size_t>(fixed_stages))
    out.push_back("stages: the case declares " + std::to_string(nb) + " stage(s); the run has started " +
                  std::to_string(fixed_stages));
  for (auto& d : differences(a, b, fixed_stages, false)) out.push_back(std::move(d));
  return out;
}

std::vector<std::string> case_changes(const std::string& written, const std::string& given) {
  return differences(flat_case(written, "checkpoint's"), flat_case(given, "given"), std::numeric_limits<int>::max(), true);
}

std::string stage_end_path(const std::string& run_dir, const std::string& result_name) {
  return (std::filesystem::path(run_dir) / "stage_ends" / (result_name + ".ckp")).string();
}

}  // namespace claydem
