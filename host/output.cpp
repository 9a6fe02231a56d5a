#include "output.hpp"

#include <hdf5.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <stdexcept>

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

}  // namespace

void write_snapshot_h5(const std::string& path, const Snapshot& s) {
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
