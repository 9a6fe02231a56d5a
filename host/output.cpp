#include "output.hpp"

#include <hdf5.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <fmt/format.h>

#include "claydem/rigid_body.hpp"
#include "config_io.hpp"

namespace claydem {

namespace {

struct H5Handle {
  hid_t id;
  herr_t (*close)(hid_t);
  H5Handle(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  ~H5Handle() {
    if (id >= 0) close(id);
  }
  H5Handle(const H5Handle&) = delete;
  H5Handle& operator=(const H5Handle&) = delete;
  operator hid_t() const { return id; }
};

void check(herr_t e, const std::string& what) {
  if (e < 0) throw std::runtime_error("HDF5: " + what);
}

void write_array(hid_t loc, const std::string& name, const double* data, hsize_t rows, hsize_t cols) {
  hsize_t dims[2] = {rows, cols};
  H5Handle space(H5Screate_simple(cols == 1 ? 1 : 2, dims, nullptr), H5Sclose);
  H5Handle ds(H5Dcreate2(loc, name.c_str(), H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  check(ds.id, "create " + name);
  if (rows * cols > 0) check(H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), "write " + name);
}

void write_ints(hid_t loc, const std::string& name, const std::vector<int>& v) {
  hsize_t dims[1] = {v.size()};
  H5Handle space(H5Screate_simple(1, dims, nullptr), H5Sclose);
  H5Handle ds(H5Dcreate2(loc, name.c_str(), H5T_NATIVE_INT, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  check(ds.id, "create " + name);
  if (!v.empty()) check(H5Dwrite(ds, H5T_NATIVE_INT, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "write " + name);
}

std::vector<double> read_array(hid_t loc, const std::string& name, hsize_t& rows, hsize_t& cols) {
  H5Handle ds(H5Dopen2(loc, name.c_str(), H5P_DEFAULT), H5Dclose);
  check(ds.id, "open " + name);
  H5Handle space(H5Dget_space(ds), H5Sclose);
  hsize_t dims[2] = {0, 1};
  const int nd = H5Sget_simple_extent_dims(space, dims, nullptr);
  rows = dims[0];
  cols = nd == 2 ? dims[1] : 1;
  std::vector<double> out(rows * cols);
  if (!out.empty()) check(H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), "read " + name);
  return out;
}

std::vector<int> read_ints(hid_t loc, const std::string& name) {
  H5Handle ds(H5Dopen2(loc, name.c_str(), H5P_DEFAULT), H5Dclose);
  check(ds.id, "open " + name);
  H5Handle space(H5Dget_space(ds), H5Sclose);
  hsize_t n = H5Sget_simple_extent_npoints(space);
  std::vector<int> out(n);
  if (n) check(H5Dread(ds, H5T_NATIVE_INT, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), "read " + name);
  return out;
}

void attr_double(hid_t loc, const char* name, double v) {
  H5Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  H5Handle a(H5Acreate2(loc, name, H5T_NATIVE_DOUBLE, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check(H5Awrite(a, H5T_NATIVE_DOUBLE, &v), name);
}
void attr_int(hid_t loc, const char* name, int v) {
  H5Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  H5Handle a(H5Acreate2(loc, name, H5T_NATIVE_INT, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check(H5Awrite(a, H5T_NATIVE_INT, &v), name);
}
void attr_string(hid_t loc, const char* name, const std::string& v) {
  H5Handle type(H5Tcopy(H5T_C_S1), H5Tclose);
  H5Tset_size(type, v.size() + 1);
  H5Handle space(H5Screate(H5S_SCALAR), H5Sclose);
  H5Handle a(H5Acreate2(loc, name, type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  check(H5Awrite(a, type, v.c_str()), name);
}
double read_attr_double(hid_t loc, const char* name) {
  H5Handle a(H5Aopen(loc, name, H5P_DEFAULT), H5Aclose);
  check(a.id, std::string("attribute ") + name);
  double v = 0;
  check(H5Aread(a, H5T_NATIVE_DOUBLE, &v), name);
  return v;
}
std::string read_attr_string(hid_t loc, const char* name) {
  H5Handle a(H5Aopen(loc, name, H5P_DEFAULT), H5Aclose);
  check(a.id, std::string("attribute ") + name);
  H5Handle type(H5Aget_type(a), H5Tclose);
  std::string s(H5Tget_size(type), '\0');
  check(H5Aread(a, type, s.data()), name);
  while (!s.empty() && s.back() == '\0') s.pop_back();
  return s;
}

template <class T, int N>
std::vector<double> flatten(const std::vector<T>& v) {
  std::vector<double> out(v.size() * N);
  for (size_t i = 0; i < v.size(); ++i) {
    const double* p = reinterpret_cast<const double*>(&v[i]);
    for (int k = 0; k < N; ++k) out[i * N + k] = p[k];
  }
  return out;
}

// Creates an HDF5 file at a temporary name; commit() renames it over the target.
struct AtomicH5 {
  std::string path, tmp;
  hid_t file;
  explicit AtomicH5(const std::string& p) : path(p), tmp(p + ".tmp." + std::to_string(::getpid())) {
    file = H5Fcreate(tmp.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    if (file < 0) throw std::runtime_error(path + ": cannot create HDF5 file");
  }
  void commit() {
    H5Fflush(file, H5F_SCOPE_GLOBAL);
    H5Fclose(file);
    file = -1;
    if (FILE* f = std::fopen(tmp.c_str(), "rb")) {
      ::fsync(fileno(f));
      std::fclose(f);
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) throw std::runtime_error(path + ": rename failed");
  }
  ~AtomicH5() {
    if (file >= 0) {
      H5Fclose(file);
      std::remove(tmp.c_str());
    }
  }
};

void write_ints2(hid_t loc, const std::string& name, const std::vector<int>& v, hsize_t cols) {
  hsize_t dims[2] = {v.size() / cols, cols};
  H5Handle space(H5Screate_simple(2, dims, nullptr), H5Sclose);
  H5Handle ds(H5Dcreate2(loc, name.c_str(), H5T_NATIVE_INT, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  check(ds.id, "create " + name);
  if (!v.empty()) check(H5Dwrite(ds, H5T_NATIVE_INT, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "write " + name);
}

void write_floats(hid_t loc, const std::string& name, const std::vector<float>& v, hsize_t cols) {
  hsize_t dims[2] = {v.size() / cols, cols};
  H5Handle space(H5Screate_simple(cols == 1 ? 1 : 2, dims, nullptr), H5Sclose);
  H5Handle ds(H5Dcreate2(loc, name.c_str(), H5T_NATIVE_FLOAT, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  check(ds.id, "create " + name);
  if (!v.empty()) check(H5Dwrite(ds, H5T_NATIVE_FLOAT, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "write " + name);
}

// The region the walls are drawn over: the cylinder's radius and the side planes bound x and y, the bottom and
// top platens bound z; the platelets' extent fills in what no wall bounds.
void scene_bounds(const Snapshot& s, Vec3& lo, Vec3& hi) {
  lo = {1e300, 1e300, 1e300};
  hi = {-1e300, -1e300, -1e300};
  for (const auto& p : s.state.pos)
    for (int a = 0; a < 3; ++a) {
      (&lo.x)[a] = std::min((&lo.x)[a], (&p.x)[a]);
      (&hi.x)[a] = std::max((&hi.x)[a], (&p.x)[a]);
    }
  bool bounded_lo[3] = {false, false, false}, bounded_hi[3] = {false, false, false};
  for (const auto& w : s.walls) {
    if (w.type == WallType::CylinderInside) {
      lo.x = w.point.x - w.radius; hi.x = w.point.x + w.radius;
      lo.y = w.point.y - w.radius; hi.y = w.point.y + w.radius;
      bounded_lo[0] = bounded_lo[1] = bounded_hi[0] = bounded_hi[1] = true;
      continue;
    }
    for (int a = 0; a < 3; ++a) {
      const double n = (&w.normal.x)[a];
      if (std::fabs(n) < 0.999) continue;
      // Inward normal +axis: the wall is the lower bound on that axis.
      if (n > 0) { (&lo.x)[a] = (&w.point.x)[a]; bounded_lo[a] = true; }
      else { (&hi.x)[a] = (&w.point.x)[a]; bounded_hi[a] = true; }
    }
  }
  for (int a = 0; a < 3; ++a) {
    if ((&lo.x)[a] > (&hi.x)[a]) { (&lo.x)[a] = -1; (&hi.x)[a] = 1; }
    if (!bounded_lo[a] && !bounded_hi[a]) { (&lo.x)[a] -= 0.5; (&hi.x)[a] += 0.5; }
  }
}

void write_wall_meshes(hid_t render, const Snapshot& s) {
  H5Handle g(H5Gcreate2(render, "walls", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  Vec3 lo, hi;
  scene_bounds(s, lo, hi);
  for (size_t k = 0; k < s.walls.size(); ++k) {
    const Wall& w = s.walls[k];
    std::vector<Vec3> pts;
    std::vector<int> quads;
    if (w.type == WallType::CylinderInside) {
      constexpr int kSegments = 48;
      for (int i = 0; i < kSegments; ++i) {
        const double phi = 2 * M_PI * i / kSegments;
        const double x = w.point.x + w.radius * std::cos(phi), y = w.point.y + w.radius * std::sin(phi);
        pts.push_back({x, y, lo.z});
        pts.push_back({x, y, hi.z});
        const int j = (i + 1) % kSegments;
        quads.insert(quads.end(), {2 * i, 2 * j, 2 * j + 1, 2 * i + 1});
      }
    } else {
      // A plane: the rectangle of the scene bounds on it (axis-aligned), else a square about the bounds' centre.
      const Vec3 n = w.normal;
      int axis = -1;
      for (int a = 0; a < 3; ++a) if (std::fabs((&n.x)[a]) >= 0.999) axis = a;
      if (axis >= 0) {
        const int u = (axis + 1) % 3, v = (axis + 2) % 3;
        const double c[4][2] = {{(&lo.x)[u], (&lo.x)[v]}, {(&hi.x)[u], (&lo.x)[v]}, {(&hi.x)[u], (&hi.x)[v]}, {(&lo.x)[u], (&hi.x)[v]}};
        for (const auto& cc : c) {
          Vec3 p = w.point;
          (&p.x)[u] = cc[0];
          (&p.x)[v] = cc[1];
          pts.push_back(p);
        }
      } else {
        const Vec3 mid = 0.5 * (lo + hi);
        const Vec3 centre = mid - dot(mid - w.point, n) * n;
        const Vec3 t0 = std::fabs(n.x) < 0.9 ? cross(n, Vec3{1, 0, 0}) : cross(n, Vec3{0, 1, 0});
        const Vec3 t1 = (1.0 / norm(t0)) * t0;
        const Vec3 t2 = cross(n, t1);
        const double half = 0.5 * norm(hi - lo);
        for (const auto& [a, b] : {std::pair{-1, -1}, std::pair{1, -1}, std::pair{1, 1}, std::pair{-1, 1}})
          pts.push_back(centre + (a * half) * t1 + (b * half) * t2);
      }
      quads = {0, 1, 2, 3};
    }
    const std::string name = w.name.empty() ? fmt::format("wall{}", k) : w.name;
    H5Handle wg(H5Gcreate2(g, name.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    write_array(wg, "points", flatten<Vec3, 3>(pts).data(), pts.size(), 3);
    write_ints2(wg, "quads", quads, 4);
  }
}

void write_render_group(hid_t file, const Snapshot& s, const PlateletTemplate* t) {
  H5Handle render(H5Gcreate2(file, "render", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  const int n = s.state.count();
  {
    H5Handle g(H5Gcreate2(render, "platelets", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    std::vector<Vec3> normal(n);
    for (int i = 0; i < n; ++i) normal[i] = body_normal(s.state.quat[i]);
    write_array(g, "normal", flatten<Vec3, 3>(normal).data(), n, 3);
  }
  write_wall_meshes(render, s);
  if (t) {
    H5Handle g(H5Gcreate2(render, "spheres", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    const size_t ns = static_cast<size_t>(n) * t->count();
    std::vector<float> pos(3 * ns), radius(ns);
    std::vector<int> kind(ns), platelet(ns);
    for (int i = 0; i < n; ++i) {
      const Mat3 rm = rotation_matrix(s.state.quat[i]);
      const Vec3* off = t->offsets_of_platelet(s.state.id[i]);
      for (int k = 0; k < t->count(); ++k) {
        const size_t q = static_cast<size_t>(i) * t->count() + k;
        const Vec3 x = s.state.pos[i] + rm * off[k];
        pos[3 * q] = static_cast<float>(x.x); pos[3 * q + 1] = static_cast<float>(x.y); pos[3 * q + 2] = static_cast<float>(x.z);
        radius[q] = static_cast<float>(t->radius[k]);
        kind[q] = t->kind[k];
        platelet[q] = s.state.id[i];
      }
    }
    write_floats(g, "pos", pos, 3);
    write_floats(g, "radius", radius, 1);
    write_ints(g, "kind", kind);
    write_ints(g, "platelet", platelet);
  }
}

}  // namespace

void write_snapshot_h5(const std::string& path, const Snapshot& s, const PlateletTemplate* spheres) {
  AtomicH5 f(path);
  attr_double(f.file, "step", static_cast<double>(s.step));
  attr_double(f.file, "time_us", s.time);
  attr_string(f.file, "stage", s.stage);
  attr_string(f.file, "case", s.case_name);
  attr_string(f.file, "units", "um, pg, us, nN; quat maps body to world; angmom in body frame");
  {
    H5Handle g(H5Gcreate2(f.file, "platelets", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    const hsize_t n = s.state.count();
    write_ints(g, "id", s.state.id);
    write_array(g, "pos", flatten<Vec3, 3>(s.state.pos).data(), n, 3);
    write_array(g, "quat", flatten<Quat, 4>(s.state.quat).data(), n, 4);
    write_array(g, "vel", flatten<Vec3, 3>(s.state.vel).data(), n, 3);
    write_array(g, "angmom", flatten<Vec3, 3>(s.state.angmom).data(), n, 3);
    write_array(g, "force", flatten<Vec3, 3>(s.state.force).data(), n, 3);
    write_array(g, "torque", flatten<Vec3, 3>(s.state.torque).data(), n, 3);
  }
  {
    H5Handle g(H5Gcreate2(f.file, "walls", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    std::vector<int> type;
    std::vector<Vec3> point, normal;
    std::vector<double> radius, speed;
    std::string names;
    for (const auto& w : s.walls) {
      type.push_back(static_cast<int>(w.type));
      point.push_back(w.point);
      normal.push_back(w.normal);
      radius.push_back(w.radius);
      speed.push_back(w.speed);
      names += (names.empty() ? "" : ",") + w.name;
    }
    write_ints(g, "type", type);
    write_array(g, "point", flatten<Vec3, 3>(point).data(), point.size(), 3);
    write_array(g, "normal", flatten<Vec3, 3>(normal).data(), normal.size(), 3);
    write_array(g, "radius", radius.data(), radius.size(), 1);
    write_array(g, "speed", speed.data(), speed.size(), 1);
    attr_string(g, "names", names);
  }
  {
    H5Handle g(H5Gcreate2(f.file, "box", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    const double lo[3] = {s.box.lo.x, s.box.lo.y, s.box.lo.z}, hi[3] = {s.box.hi.x, s.box.hi.y, s.box.hi.z};
    write_array(g, "lo", lo, 3, 1);
    write_array(g, "hi", hi, 3, 1);
    write_ints(g, "periodic", {s.box.periodic[0], s.box.periodic[1], s.box.periodic[2]});
  }
  write_render_group(f.file, s, spheres);
  f.commit();
}

Snapshot read_snapshot_h5(const std::string& path) {
  H5Handle file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (file.id < 0) throw std::runtime_error(path + ": cannot open snapshot");
  Snapshot s;
  s.step = static_cast<long long>(read_attr_double(file, "step"));
  s.time = read_attr_double(file, "time_us");
  s.stage = read_attr_string(file, "stage");
  s.case_name = read_attr_string(file, "case");
  hsize_t r, c;
  {
    H5Handle g(H5Gopen2(file, "platelets", H5P_DEFAULT), H5Gclose);
    s.state.id = read_ints(g, "id");
    const int n = static_cast<int>(s.state.id.size());
    auto ids = s.state.id;
    s.state.resize(n);
    s.state.id = ids;
    auto load3 = [&](const char* name, std::vector<Vec3>& out) {
      auto v = read_array(g, name, r, c);
      for (int i = 0; i < n; ++i) out[i] = {v[3 * i], v[3 * i + 1], v[3 * i + 2]};
    };
    load3("pos", s.state.pos);
    load3("vel", s.state.vel);
    load3("angmom", s.state.angmom);
    load3("force", s.state.force);
    load3("torque", s.state.torque);
    auto q = read_array(g, "quat", r, c);
    for (int i = 0; i < n; ++i) s.state.quat[i] = {q[4 * i], q[4 * i + 1], q[4 * i + 2], q[4 * i + 3]};
  }
  {
    H5Handle g(H5Gopen2(file, "walls", H5P_DEFAULT), H5Gclose);
    auto type = read_ints(g, "type");
    auto point = read_array(g, "point", r, c);
    auto normal = read_array(g, "normal", r, c);
    auto radius = read_array(g, "radius", r, c);
    auto speed = read_array(g, "speed", r, c);
    std::string names = read_attr_string(g, "names");
    size_t start = 0;
    for (size_t i = 0; i < type.size(); ++i) {
      Wall w;
      w.type = static_cast<WallType>(type[i]);
      w.point = {point[3 * i], point[3 * i + 1], point[3 * i + 2]};
      w.normal = {normal[3 * i], normal[3 * i + 1], normal[3 * i + 2]};
      w.radius = radius[i];
      w.speed = speed[i];
      const size_t comma = names.find(',', start);
      w.name = names.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
      start = comma == std::string::npos ? names.size() : comma + 1;
      s.walls.push_back(w);
    }
  }
  {
    H5Handle g(H5Gopen2(file, "box", H5P_DEFAULT), H5Gclose);
    auto lo = read_array(g, "lo", r, c);
    auto hi = read_array(g, "hi", r, c);
    auto per = read_ints(g, "periodic");
    s.box.lo = {lo[0], lo[1], lo[2]};
    s.box.hi = {hi[0], hi[1], hi[2]};
    for (int a = 0; a < 3; ++a) s.box.periodic[a] = per[a] != 0;
  }
  return s;
}

void write_template_h5(const std::string& path, const PlateletTemplate& t) {
  AtomicH5 f(path);
  // All template variants, one after the other: sphere i of variant v is row v * count + i.
  write_array(f.file, "offset", flatten<Vec3, 3>(t.offset).data(), static_cast<int>(t.offset.size()), 3);
  attr_int(f.file, "variants", t.variants);
  write_array(f.file, "radius", t.radius.data(), t.count(), 1);
  std::vector<int> kind(t.kind.begin(), t.kind.end());
  write_ints(f.file, "kind", kind);
  attr_double(f.file, "mass_pg", t.mass);
  const double I[3] = {t.inertia.x, t.inertia.y, t.inertia.z};
  write_array(f.file, "inertia", I, 3, 1);
  attr_double(f.file, "thickness_um", t.thickness);
  attr_string(f.file, "inertia_source", t.inertia_source);
  f.commit();
}

SeriesWriter::SeriesWriter(std::string csv_path, std::string h5_path, std::vector<std::string> columns, bool append,
                           const std::string& comment)
    : csv_(std::move(csv_path)), h5_(std::move(h5_path)), columns_(std::move(columns)), data_(columns_.size()) {
  if (append) {
    // Resume: reload the rows already written so the HDF5 copy stays complete.
    std::ifstream in(csv_);
    std::string line;
    bool header = true;
    while (std::getline(in, line)) {
      if (!line.empty() && line[0] == '#') continue;
      if (header) { header = false; continue; }
      size_t start = 0;
      for (size_t c = 0; c < columns_.size(); ++c) {
        size_t comma = line.find(',', start);
        data_[c].push_back(std::stod(line.substr(start, comma - start)));
        start = comma + 1;
      }
    }
    return;
  }
  std::ofstream out(csv_, std::ios::trunc);
  if (!comment.empty()) out << comment << (comment.back() == '\n' ? "" : "\n");
  for (size_t i = 0; i < columns_.size(); ++i) out << (i ? "," : "") << columns_[i];
  out << "\n";
  out.flush();
  // A full disk must stop the run, not drop rows silently.
  if (!out)
    throw std::runtime_error(csv_ + ": cannot append a series row (" + std::strerror(errno ? errno : EIO) + ")");
}

void SeriesWriter::add_row(const std::vector<double>& values) {
  if (values.size() != columns_.size()) throw std::logic_error("series row has the wrong number of columns");
  std::ofstream out(csv_, std::ios::app);
  out.precision(12);
  for (size_t i = 0; i < values.size(); ++i) {
    out << (i ? "," : "") << values[i];
    data_[i].push_back(values[i]);
  }
  out << "\n";
  out.flush();
  // A full disk must stop the run, not drop rows silently.
  if (!out)
    throw std::runtime_error(csv_ + ": cannot append a series row (" + std::strerror(errno ? errno : EIO) + ")");
}

void SeriesWriter::flush_h5() const {
  if (h5_.empty()) return;
  AtomicH5 f(h5_);
  for (size_t c = 0; c < columns_.size(); ++c) write_array(f.file, columns_[c], data_[c].data(), data_[c].size(), 1);
  f.commit();
}

const std::vector<double>& SeriesWriter::column(const std::string& name) const {
  for (size_t c = 0; c < columns_.size(); ++c)
    if (columns_[c] == name) return data_[c];
  throw std::out_of_range("no series column " + name);
}

}  // namespace claydem

namespace claydem {

namespace {

std::string xml_escape(const std::string& s) {
  std::string o;
  for (char c : s) {
    switch (c) {
      case '&': o += "&amp;"; break;
      case '<': o += "&lt;"; break;
      case '>': o += "&gt;"; break;
      case '"': o += "&quot;"; break;
      case '\'': o += "&apos;"; break;
      default: o += c;
    }
  }
  return o;
}

bool h5_exists(hid_t loc, const std::string& path) {
  // Each component must exist before the next is asked for (H5Lexists does not walk missing groups).
  size_t start = 0;
  while (start < path.size()) {
    size_t slash = path.find('/', start);
    const std::string prefix = path.substr(0, slash);
    if (!prefix.empty() && H5Lexists(loc, prefix.c_str(), H5P_DEFAULT) <= 0) return false;
    if (slash == std::string::npos) break;
    start = slash + 1;
  }
  return true;
}

std::vector<hsize_t> h5_dims(hid_t loc, const std::string& path) {
  H5Handle ds(H5Dopen2(loc, path.c_str(), H5P_DEFAULT), H5Dclose);
  check(ds.id, "open " + path);
  H5Handle space(H5Dget_space(ds), H5Sclose);
  hsize_t dims[4] = {0, 0, 0, 0};
  const int nd = H5Sget_simple_extent_dims(space, dims, nullptr);
  return std::vector<hsize_t>(dims, dims + std::max(nd, 0));
}

std::string dims_text(const std::vector<hsize_t>& d) {
  std::string o;
  for (size_t i = 0; i < d.size(); ++i) o += (i ? " " : "") + std::to_string(d[i]);
  return o;
}

struct XdmfItem {
  std::string file;  // the HDF5 file, relative to run.xdmf
  hid_t h5;
  std::string item(const std::string& path, const std::string& number_type, int precision) const {
    return fmt::format("<DataItem Dimensions=\"{}\" NumberType=\"{}\" Precision=\"{}\" Format=\"HDF\">{}:{}</DataItem>",
                       dims_text(h5_dims(h5, path)), number_type, precision, xml_escape(file), xml_escape(path));
  }
  std::string attribute(const std::string& name, const std::string& path, const std::string& number_type,
                        int precision) const {
    const bool vector = h5_dims(h5, path).size() == 2;
    return fmt::format("          <Attribute Name=\"{}\" AttributeType=\"{}\" Center=\"Node\">\n            {}\n"
                       "          </Attribute>\n",
                       name, vector ? "Vector" : "Scalar", item(path, number_type, precision));
  }
};

}  // namespace

void write_run_xdmf(const std::string& run_dir) {
  namespace fs = std::filesystem;
  std::vector<std::string> files;
  for (const auto& e : fs::directory_iterator(run_dir)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("snapshot_", 0) == 0 && e.path().extension() == ".h5") files.push_back(name);
  }
  std::sort(files.begin(), files.end());
  std::string x = "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"3.0\">\n  <Domain>\n"
                  "    <Grid Name=\"run\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
  for (const auto& name : files) {
    H5Handle file(H5Fopen((run_dir + "/" + name).c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    if (file.id < 0) throw std::runtime_error(run_dir + "/" + name + ": cannot open snapshot for run.xdmf");
    const XdmfItem d{name, file.id};
    const double time = read_attr_double(file, "time_us");
    const std::string stem = name.substr(0, name.size() - 3);
    x += fmt::format("      <Grid Name=\"{}\" GridType=\"Collection\" CollectionType=\"Spatial\">\n"
                     "        <Time Value=\"{:.17g}\"/>\n", xml_escape(stem), time);
    const hsize_t n = h5_dims(file, "/platelets/pos").at(0);
    const bool render = h5_exists(file, "render");
    if (n > 0) {
      x += fmt::format("        <Grid Name=\"platelets\" GridType=\"Uniform\">\n"
                       "          <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{}\" NodesPerElement=\"1\"/>\n"
                       "          <Geometry GeometryType=\"XYZ\">\n            {}\n          </Geometry>\n",
                       n, d.item("/platelets/pos", "Float", 8));
      x += d.attribute("id", "/platelets/id", "Int", 4);
      x += d.attribute("velocity", "/platelets/vel", "Float", 8);
      x += d.attribute("force", "/platelets/force", "Float", 8);
      if (render && h5_exists(file, "render/platelets/normal")) x += d.attribute("normal", "/render/platelets/normal", "Float", 8);
      x += "        </Grid>\n";
    }
    if (render && h5_exists(file, "render/walls")) {
      H5Handle g(H5Gopen2(file, "render/walls", H5P_DEFAULT), H5Gclose);
      H5G_info_t info;
      check(H5Gget_info(g, &info), "render/walls");
      for (hsize_t k = 0; k < info.nlinks; ++k) {
        char wall[256] = {0};
        H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, k, wall, sizeof(wall) - 1, H5P_DEFAULT);
        const std::string base = std::string("/render/walls/") + wall;
        x += fmt::format("        <Grid Name=\"wall_{}\" GridType=\"Uniform\">\n"
                         "          <Topology TopologyType=\"Quadrilateral\" NumberOfElements=\"{}\">\n            {}\n"
                         "          </Topology>\n"
                         "          <Geometry GeometryType=\"XYZ\">\n            {}\n          </Geometry>\n        </Grid>\n",
                         xml_escape(wall), h5_dims(file, base + "/quads").at(0), d.item(base + "/quads", "Int", 4),
                         d.item(base + "/points", "Float", 8));
      }
    }
    if (render && h5_exists(file, "render/spheres/pos")) {
      x += fmt::format("        <Grid Name=\"spheres\" GridType=\"Uniform\">\n"
                       "          <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{}\" NodesPerElement=\"1\"/>\n"
                       "          <Geometry GeometryType=\"XYZ\">\n            {}\n          </Geometry>\n",
                       h5_dims(file, "/render/spheres/pos").at(0), d.item("/render/spheres/pos", "Float", 4));
      x += d.attribute("radius", "/render/spheres/radius", "Float", 4);
      x += d.attribute("kind", "/render/spheres/kind", "Int", 4);
      x += d.attribute("platelet", "/render/spheres/platelet", "Int", 4);
      x += "        </Grid>\n";
    }
    x += "      </Grid>\n";
  }
  x += "    </Grid>\n  </Domain>\n</Xdmf>\n";
  write_file_atomic(run_dir + "/run.xdmf", x);
}

}  // namespace claydem
