#include "config_io.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

namespace claydem {

namespace {
std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::string cur;
  std::istringstream is(s);
  while (std::getline(is, cur, sep)) {
    size_t a = cur.find_first_not_of(" \t\r"), b = cur.find_last_not_of(" \t\r");
    out.push_back(a == std::string::npos ? "" : cur.substr(a, b - a + 1));
  }
  return out;
}
double to_double(const std::string& s, const std::string& where) {
  try {
    size_t used = 0;
    double v = std::stod(s, &used);
    if (used != s.size()) throw std::invalid_argument(s);
    return v;
  } catch (const std::exception&) {
    throw std::runtime_error(where + ": '" + s + "' is not a number");
  }
}
}  // namespace

void write_file_atomic(const std::string& path, const std::string& content) {
  // Every failure (a full disk shows as ENOSPC in write, fsync or close) leaves the previous file as it was
  // and removes the temporary.
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  auto fail = [&](const char* what, int err) {
    ::unlink(tmp.c_str());
    throw std::runtime_error(path + ": " + what + " failed (" + std::strerror(err) + "); the previous " + path +
                             ", if any, is unchanged");
  };
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  if (fd < 0)
    throw std::runtime_error(path + ": cannot write (" + tmp + ": " + std::strerror(errno) + ")");
  size_t done = 0;
  while (done < content.size()) {
    ssize_t w = ::write(fd, content.data() + done, content.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const int err = w < 0 ? errno : ENOSPC;
      ::close(fd);
      fail("write", err);
    }
    done += static_cast<size_t>(w);
  }
  if (::fsync(fd) != 0) {
    const int err = errno;
    ::close(fd);
    fail("fsync", err);
  }
  if (::close(fd) != 0) fail("close", errno);
  if (std::rename(tmp.c_str(), path.c_str()) != 0) fail("rename", errno);
  // Make the rename itself durable (best effort: not every file system lets a directory be fsynced).
  const auto slash = path.find_last_of('/');
  const std::string folder = slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  const int dfd = ::open(folder.c_str(), O_RDONLY | O_DIRECTORY);
  if (dfd >= 0) {
    (void)::fsync(dfd);
    ::close(dfd);
  }
}

PosesFile read_poses_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open poses file");
  PosesFile f;
  std::string line;
  int lineno = 0;
  bool header_seen = false;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string where = path + ":" + std::to_string(lineno);
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    if (line[0] == '#') {
      const auto pos = line.find("box");
      const auto colon = line.find(':');
      if (pos != std::string::npos && colon != std::string::npos && pos < colon) {
        auto v = split(line.substr(colon + 1), ' ');
        std::vector<double> nums;
        for (auto& s : v)
          if (!s.empty()) nums.push_back(to_double(s, where));
        if (nums.size() != 6) throw std::runtime_error(where + ": box line needs 6 numbers: xlo xhi ylo yhi zlo zhi");
        Box b;
        b.lo = {nums[0], nums[2], nums[4]};
        b.hi = {nums[1], nums[3], nums[5]};
        for (int a = 0; a < 3; ++a) {
          b.periodic[a] = true;
          if (!((&b.hi.x)[a] > (&b.lo.x)[a])) throw std::runtime_error(where + ": box hi must exceed lo");
        }
        f.box = b;
      }
      continue;
    }
    auto c = split(line, ',');
    if (!header_seen && !c.empty() && c[0] == "id") {
      header_seen = true;
      if (c.size() != 8) throw std::runtime_error(where + ": header must be id,x,y,z,qw,qx,qy,qz");
      continue;
    }
    if (c.size() != 8) throw std::runtime_error(where + ": expected 8 columns id,x,y,z,qw,qx,qy,qz, got " + std::to_string(c.size()));
    double v[8];
    static const char* const column[8] = {"id", "x", "y", "z", "qw", "qx", "qy", "qz"};
    for (int i = 0; i < 8; ++i) {
      v[i] = to_double(c[i], where);
      // stod accepts "nan" and "inf": a pose must be finite.
      if (!std::isfinite(v[i])) throw std::runtime_error(where + ": " + column[i] + " = '" + c[i] + "' is not a finite number");
    }
    if (v[0] < 0 || v[0] > 2147483647.0 || v[0] != std::floor(v[0]))
      throw std::runtime_error(where + ": id = '" + c[0] + "' must be a whole number in [0, 2147483647]");
    const double qn = std::sqrt(v[4] * v[4] + v[5] * v[5] + v[6] * v[6] + v[7] * v[7]);
    if (!(std::fabs(qn - 1.0) <= 1e-3))
      throw std::runtime_error(where + ": quaternion qw,qx,qy,qz is not unit length (|q| = " + std::to_string(qn) +
                               ", allowed 1 +- 1e-3)");
    f.state.add({v[1], v[2], v[3]}, normalized(Quat{v[4], v[5], v[6], v[7]}));
    f.state.id.back() = static_cast<int>(v[0]);
    f.line.push_back(lineno);
    for (size_t k = 0; k + 1 < f.line.size(); ++k)
      if (f.state.id[k] == f.state.id.back())
        throw std::runtime_error(where + ": id " + c[0] + " repeats the id of line " + std::to_string(f.line[k]));
  }
  if (f.state.count() == 0) throw std::runtime_error(path + ": no platelets");
  return f;
}

void write_poses_csv(const std::string& path, const PlateletState& s, const Box* box) {
  std::ostringstream o;
  o.precision(17);
  o << "# claydem platelet poses; units um; quaternion maps body to world frame\n";
  if (box && box->any_periodic())
    o << "# box xlo xhi ylo yhi zlo zhi: " << box->lo.x << " " << box->hi.x << " " << box->lo.y << " " << box->hi.y
      << " " << box->lo.z << " " << box->hi.z << "\n";
  o << "id,x,y,z,qw,qx,qy,qz\n";
  for (int i = 0; i < s.count(); ++i)
    o << s.id[i] << "," << s.pos[i].x << "," << s.pos[i].y << "," << s.pos[i].z << "," << s.quat[i].w << ","
      << s.quat[i].x << "," << s.quat[i].y << "," << s.quat[i].z << "\n";
  write_file_atomic(path, o.str());
}

PlateletTemplate read_template_csv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error(path + ": cannot open template file");
  PlateletTemplate t;
  std::string line;
  int lineno = 0;
  while (std::getline(in, line)) {
    ++lineno;
    const std::string where = path + ":" + std::to_string(lineno);
    if (line.find_first_not_of(" \t\r") == std::string::npos || line[0] == '#') continue;
    auto c = split(line, ',');
    if (c.size() == 5 && c[0] == "x") continue;
    if (c.size() != 5) throw std::runtime_error(where + ": expected x,y,z,radius,kind");
    const double r = to_double(c[3], where);
    if (!(r > 0) || !std::isfinite(r)) throw std::runtime_error(where + ": radius must be positive and finite");
    unsigned char k;
    if (c[4] == "face" || c[4] == "0") k = kFace;
    else if (c[4] == "edge" || c[4] == "1") k = kEdge;
    else throw std::runtime_error(where + ": kind must be face or edge (or 0 = face, 1 = edge), got '" + c[4] + "'");
    const Vec3 p{to_double(c[0], where), to_double(c[1], where), to_double(c[2], where)};
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      throw std::runtime_error(where + ": x,y,z must be finite numbers");
    t.offset.push_back(p);
    t.unjittered.push_back(p);
    t.radius.push_back(r);
    t.kind.push_back(k);
    t.perimeter.push_back(0);
  }
  if (t.count() == 0) throw std::runtime_error(path + ": no spheres");
  return t;
}

void write_template_csv(const std::string& path, const PlateletTemplate& t) {
  std::ostringstream o;
  o.precision(17);
  o << "# claydem platelet template; body frame: origin at the centre of mass, principal axes, z the normal "
       "(largest moment); units um; poses written by the same run are in this frame\n";
  o << "# mass_pg " << t.mass << " inertia_pg_um2 " << t.inertia.x << " " << t.inertia.y << " " << t.inertia.z << "\n";
  if (t.variants > 1)
    o << "# variant 0 of " << t.variants << " jittered variants (template.h5 holds all; platelet id i uses i % "
      << t.variants << ")\n";
  o << "x,y,z,radius,kind\n";
  for (int i = 0; i < t.count(); ++i)
    o << t.offset[i].x << "," << t.offset[i].y << "," << t.offset[i].z << "," << t.radius[i] << ","
      << (t.kind[i] == kFace ? "face" : "edge") << "\n";
  write_file_atomic(path, o.str());
}

void pose_from_file_frame(const PlateletTemplate& t, Vec3& x, Quat& q) {
  if (!t.reframed()) return;
  x += rotate(q, t.file_com);
  q = normalized(q * t.file_axes);
}

void pose_to_file_frame(const PlateletTemplate& t, Vec3& x, Quat& q) {
  if (!t.reframed()) return;
  q = normalized(q * conj(t.file_axes));
  x -= rotate(q, t.file_com);
}

void poses_from_file_frame(const PlateletTemplate& t, PlateletState& s) {
  for (int i = 0; i < s.count(); ++i) pose_from_file_frame(t, s.pos[i], s.quat[i]);
}

std::string template_frame_note(const PlateletTemplate& t, const std::string& file) {
  if (file.empty()) return "generated template: body frame = centre of mass, principal axes, z the normal";
  if (file.size() > 3 && file.compare(file.size() - 3, 3, ".h5") == 0)
    return "template_file " + file + " (claydem template.h5: " + std::to_string(t.variants) +
           " variant(s), body frame, mass and inertia as written) kept as it is; poses used as written";
  if (!t.reframed())
    return "template_file " + file + " kept in its own frame (already centred and in principal axes, z the normal)";
  const double w = std::min(1.0, std::fabs(t.file_axes.w));
  const double angle = 2 * std::acos(w) * 180.0 / M_PI;
  std::ostringstream o;
  o.precision(17);
  o << "template_file " << file << " re-framed to its centre of mass and principal axes: centre of mass ("
    << t.file_com.x << ", " << t.file_com.y << ", " << t.file_com.z << ") um in the file's frame, axes turned by "
    << angle << " deg (quaternion body->file " << t.file_axes.w << " " << t.file_axes.x << " " << t.file_axes.y << " "
    << t.file_axes.z << "); poses read for the file's frame moved to match (x' = x + R(q) c, q' = q q_axes), so "
    << "every sphere stays where the files put it; poses this run writes are in the frame of its template.csv";
  return o.str();
}

void write_template_vtk(const std::string& path, const PlateletTemplate& t) {
  std::ostringstream o;
  o.precision(10);
  o << "# vtk DataFile Version 3.0\nclaydem platelet template (apply a Glyph filter, scale by radius)\nASCII\n";
  o << "DATASET POLYDATA\nPOINTS " << t.count() << " double\n";
  for (int i = 0; i < t.count(); ++i) o << t.offset[i].x << " " << t.offset[i].y << " " << t.offset[i].z << "\n";
  o << "VERTICES " << t.count() << " " << 2 * t.count() << "\n";
  for (int i = 0; i < t.count(); ++i) o << "1 " << i << "\n";
  o << "POINT_DATA " << t.count() << "\nSCALARS radius double 1\nLOOKUP_TABLE default\n";
  for (int i = 0; i < t.count(); ++i) o << t.radius[i] << "\n";
  o << "SCALARS kind int 1\nLOOKUP_TABLE default\n";
  for (int i = 0; i < t.count(); ++i) o << static_cast<int>(t.kind[i]) << "\n";
  write_file_atomic(path, o.str());
}

}  // namespace claydem
