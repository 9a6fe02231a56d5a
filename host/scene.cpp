#include "scene.hpp"

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <unordered_map>

#include <fmt/format.h>

#include "config_io.hpp"

namespace claydem {

Quat random_quaternion(double u1, double u2, double u3) {
  // Shoemake's method.
  const double a = std::sqrt(1 - u1), b = std::sqrt(u1);
  return {a * std::sin(2 * M_PI * u2), a * std::cos(2 * M_PI * u2), b * std::sin(2 * M_PI * u3),
          b * std::cos(2 * M_PI * u3)};
}

std::vector<Wall> make_container_walls(const ContainerConfig& k) {
  std::vector<Wall> w;
  if (k.type == "none") return w;
  Wall bottom;
  bottom.name = "bottom";
  bottom.point = {0, 0, 0};
  bottom.normal = {0, 0, 1};
  w.push_back(bottom);
  if (k.top_platen) {
    Wall top;
    top.name = "top";
    top.point = {0, 0, k.height};
    top.normal = {0, 0, -1};
    w.push_back(top);
  }
  if (k.type == "cylinder") {
    Wall cyl;
    cyl.name = "cylinder";
    cyl.type = WallType::CylinderInside;
    cyl.point = {0, 0, 0};
    cyl.radius = 0.5 * k.diameter;
    w.push_back(cyl);
  } else if (k.type == "box") {
    const double h = 0.5 * k.width;
    const char* names[4] = {"xlo", "xhi", "ylo", "yhi"};
    const Vec3 pts[4] = {{-h, 0, 0}, {h, 0, 0}, {0, -h, 0}, {0, h, 0}};
    const Vec3 nrm[4] = {{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}};
    for (int i = 0; i < 4; ++i) {
      Wall s;
      s.name = names[i];
      s.point = pts[i];
      s.normal = nrm[i];
      w.push_back(s);
    }
  }
  return w;
}

double scene_volume(const SceneConfig& s) {
  if (s.periodic.enabled) {
    const Vec3 l = s.periodic.hi - s.periodic.lo;
    return l.x * l.y * l.z;
  }
  const auto& k = s.container;
  if (k.type == "cylinder") return M_PI * 0.25 * k.diameter * k.diameter * k.height;
  if (k.type == "box") return k.width * k.width * k.height;
  return 0;
}

bool platelets_may_overlap(const PlateletTemplate& t, Vec3 xa, Quat qa, Vec3 xb, Quat qb, double min_sep,
                           const Box& box) {
  Vec3 d = xb - xa;
  const Vec3 L = box.length();
  d = {min_image(d.x, box.periodic[0], L.x), min_image(d.y, box.periodic[1], L.y),
       min_image(d.z, box.periodic[2], L.z)};
  if (norm(d) >= 2 * t.bounding_radius + min_sep) return false;
  // a's spheres lie in the slab |z| <= zext and the disc rho <= bounding_radius of a's body frame.
  double zext = 0;
  for (int i = 0; i < t.count(); ++i) zext = std::max(zext, std::fabs(t.offset[i].z) + t.radius[i]);
  const Mat3 Ra = rotation_matrix(qa), Rb = rotation_matrix(qb);
  for (int i = 0; i < t.count(); ++i) {
    const Vec3 p = transpose_mul(Ra, d + Rb * t.offset[i]);
    const double reach = t.radius[i] + min_sep;
    if (std::fabs(p.z) < zext + reach && std::hypot(p.x, p.y) < t.bounding_radius + reach) return true;
  }
  return false;
}

namespace {

struct Grid {
  double cell;
  std::unordered_map<long long, std::vector<int>> cells;
  static long long key(int x, int y, int z) {
    return (static_cast<long long>(x + (1 << 20)) << 42) | (static_cast<long long>(y + (1 << 20)) << 21) |
           static_cast<long long>(z + (1 << 20));
  }
  void cell_of(Vec3 p, int c[3]) const {
    c[0] = static_cast<int>(std::floor(p.x / cell));
    c[1] = static_cast<int>(std::floor(p.y / cell));
    c[2] = static_cast<int>(std::floor(p.z / cell));
  }
  void insert(Vec3 p, int i) {
    int c[3];
    cell_of(p, c);
    cells[key(c[0], c[1], c[2])].push_back(i);
  }
};

void generate_random(const Case& c, const PlateletTemplate& t, Scene& sc) {
  const SceneConfig& s = c.scene;
  const double vol = scene_volume(s);
  const double vp = hexagon_prism_volume(c.platelet.diameter, c.platelet.thickness);
  int n = s.platelets;
  if (n == 0) n = static_cast<int>(std::lround(s.solid_fraction * vol / vp));
  if (n <= 0) throw SceneError(c.file + ": scene.solid_fraction gives no platelets in this volume");
  sc.requested = n;
  std::mt19937_64 rng(c.seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double Rb = t.bounding_radius, margin = s.min_separation + c.law_shape.cutoff;
  // Hull of the template in its body frame: every sphere lies within in-plane radius Rp and |z| <= Hz.
  double Rp = 0, Hz = 0;
  for (int i = 0; i < t.count(); ++i) {
    Rp = std::max(Rp, std::hypot(t.offset[i].x, t.offset[i].y) + t.radius[i]);
    Hz = std::max(Hz, std::fabs(t.offset[i].z) + t.radius[i]);
  }
  // Extent of an oriented platelet (normal n) along a unit direction u: the flat cylinder hull's support.
  auto extent = [&](Vec3 n, Vec3 u) {
    const double c = std::min(1.0, std::fabs(dot(n, u)));
    return Rp * std::sqrt(std::max(0.0, 1 - c * c)) + Hz * c;
  };
  // Orientation first, then a centre that keeps every sphere at least `margin` off the walls, using the
  // platelet's actual extent (a flat platelet needs only its half thickness above the bottom platen).
  const bool periodic = s.periodic.enabled;
  auto sample = [&](Quat q, Vec3& x) -> bool {
    if (periodic) {
      const Vec3 lo = s.periodic.lo, hi = s.periodic.hi;
      x = {lo.x + (hi.x - lo.x) * uni(rng), lo.y + (hi.y - lo.y) * uni(rng), lo.z + (hi.z - lo.z) * uni(rng)};
      return true;
    }
    const auto& k = s.container;
    const Vec3 n = body_normal(q);
    const double ez = extent(n, {0, 0, 1});
    const double zlo = ez + margin, zhi = k.height - ez - margin;
    if (zhi <= zlo) return false;
    const double z = zlo + (zhi - zlo) * uni(rng);
    if (k.type == "cylinder") {
      const double Rc = 0.5 * k.diameter - margin;
      const double r = Rc * std::sqrt(uni(rng)), a = 2 * M_PI * uni(rng);
      x = {r * std::cos(a), r * std::sin(a), z};
      // The farthest point from the axis lies along the radial direction or near it; bound it by the
      // radial extent plus the in-plane hull (exact for the radial direction, conservative otherwise).
      const Vec3 u{std::cos(a), std::sin(a), 0};
      const double er = extent(n, u);
      const Vec3 w{-u.y, u.x, 0};
      const double et = extent(n, w);
      return std::hypot(r + er, et) <= Rc;
    }
    const double h = 0.5 * k.width - margin;
    const double ex = extent(n, {1, 0, 0}), ey = extent(n, {0, 1, 0});
    if (h <= ex || h <= ey) return false;
    x = {-(h - ex) + 2 * (h - ex) * uni(rng), -(h - ey) + 2 * (h - ey) * uni(rng), z};
    return true;
  };
  if (!periodic) {
    const auto& k = s.container;
    const double room = k.type == "cylinder" ? 0.5 * k.diameter : 0.5 * k.width;
    if (room <= Rb + margin || k.height <= 2 * (Hz + margin))
      throw SceneError(c.file + ": scene.container is too small for one platelet (needs diameter/width > " +
                       std::to_string(2 * (Rb + margin)) + " um and height > " + std::to_string(2 * (Hz + margin)) + " um)");
  }
  Grid grid{2 * Rb + s.min_separation, {}};
  const long long max_attempts = 4000LL * n + 200000;
  long long attempts = 0;
  while (sc.state.count() < n && attempts < max_attempts) {
    ++attempts;
    const Quat q = random_quaternion(uni(rng), uni(rng), uni(rng));
    Vec3 x;
    if (!sample(q, x)) continue;
    int cc[3];
    grid.cell_of(x, cc);
    bool clash = false;
    // Periodic boxes are small enough in practice that all neighbours are checked by brute force.
    if (periodic) {
      for (int j = 0; j < sc.state.count() && !clash; ++j)
        clash = platelets_may_overlap(t, x, q, sc.state.pos[j], sc.state.quat[j], s.min_separation, sc.box);
    } else {
      for (int dx = -1; dx <= 1 && !clash; ++dx)
        for (int dy = -1; dy <= 1 && !clash; ++dy)
          for (int dz = -1; dz <= 1 && !clash; ++dz) {
            auto it = grid.cells.find(Grid::key(cc[0] + dx, cc[1] + dy, cc[2] + dz));
            if (it == grid.cells.end()) continue;
            for (int j : it->second)
              if (platelets_may_overlap(t, x, q, sc.state.pos[j], sc.state.quat[j], s.min_separation, sc.box)) {
                clash = true;
                break;
              }
          }
    }
    if (clash) continue;
    grid.insert(x, sc.state.count());
    sc.state.add(x, q);
  }
  if (sc.state.count() < n) {
    std::ostringstream os;
    os << c.file << ": scene: placed only " << sc.state.count() << " of " << n << " platelets (solid fraction "
       << sc.state.count() * vp / vol << " of " << n * vp / vol << ") after " << attempts
       << " attempts; lower scene.solid_fraction or scene.min_separation";
    throw SceneError(os.str());
  }
}

void generate_stacks(const Case& c, const PlateletTemplate& t, Scene& sc) {
  // Columns of parallel platelets, FF separation stack_gap, each rotated randomly about the normal,
  // on a square grid in a periodic box sized to the column count.
  const SceneConfig& s = c.scene;
  if (s.periodic.enabled)
    throw SceneError(c.file + ": scene.periodic: source = \"stacks\" sizes its own periodic box to the columns; "
                     "remove [scene.periodic] (the box used is recorded in case.resolved.toml)");
  const int h = s.stack_height;
  const int columns = (s.platelets + h - 1) / h;
  const int nx = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(columns))));
  const int ny = (columns + nx - 1) / nx;
  const double pitch_z = t.thickness + s.stack_gap;
  double pitch = 2 * t.bounding_radius + c.law_shape.cutoff + 0.01;
  if (s.solid_fraction > 0) {
    const double vp = hexagon_prism_volume(c.platelet.diameter, c.platelet.thickness);
    pitch = std::sqrt(vp / (s.solid_fraction * pitch_z));
    // Columns closer than two bounding radii overlap at some rotation about the normal (each is drawn at random):
    // the pitch was once floored at sqrt(3) R, which let neighbouring corners interpenetrate and the first step
    // blow up. Refuse instead of moving the platelets.
    const double fmax = vp / (4 * t.bounding_radius * t.bounding_radius * pitch_z);
    if (pitch < 2 * t.bounding_radius)
      throw SceneError(fmt::format("{}: scene.solid_fraction = {} with scene.stack_gap = {} um puts the columns {:.4g} "
                                   "um apart, less than a platelet's span {:.4g} um, so neighbouring platelets "
                                   "overlap; allowed: solid_fraction <= {:.4g} at this gap (or 0: columns just out "
                                   "of reach)",
                                   c.file, s.solid_fraction, s.stack_gap, pitch, 2 * t.bounding_radius, fmax));
  }
  sc.box.lo = {0, 0, 0};
  sc.box.hi = {nx * pitch, ny * pitch, h * pitch_z};
  for (int a = 0; a < 3; ++a) sc.box.periodic[a] = true;
  sc.box_source = "scene.source = \"stacks\" (sized to the columns)";
  std::mt19937_64 rng(c.seed);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  int placed = 0;
  for (int col = 0; col < columns; ++col) {
    const double cx = (col % nx + 0.5) * pitch, cy = (col / nx + 0.5) * pitch;
    for (int k = 0; k < h && placed < s.platelets; ++k, ++placed)
      sc.state.add({cx, cy, (k + 0.5) * pitch_z}, quat_from_axis_angle({0, 0, 1}, 2 * M_PI * uni(rng)));
  }
  sc.requested = s.platelets;
}

// A platelet given by the user (poses file or [[scene.platelet]]) must lie inside its container: every
// sphere of its template variant at least law r_min from every wall (closer, the force is clamped; beyond,
// the platelet is outside). Planes across a periodic axis bound nothing and are skipped.
void check_inside_container(const Case& c, const PlateletTemplate& t, const Scene& sc, const std::vector<int>& lines) {
  const double gap = c.law_shape.r_min;
  for (int p = 0; p < sc.state.count(); ++p) {
    const Mat3 R = rotation_matrix(sc.state.quat[p]);
    const Vec3* off = t.offsets(template_variant(sc.state.id[p], t.variants));
    for (const auto& w : sc.walls) {
      if (w.type == WallType::Plane) {
        bool across_periodic = false;
        for (int a = 0; a < 3; ++a) across_periodic = across_periodic || (sc.box.periodic[a] && (&w.normal.x)[a] != 0);
        if (across_periodic) continue;
      }
      double worst = INFINITY;
      for (int i = 0; i < t.count(); ++i) {
        Vec3 dir;
        worst = std::min(worst, wall_separation(static_cast<int>(w.type), w.point, w.normal, w.radius,
                                                sc.state.pos[p] + R * off[i], t.radius[i], dir));
      }
      if (worst < gap) {
        const std::string where =
            c.scene.source == "file"
                ? c.scene.poses_file + ":" + std::to_string(p < static_cast<int>(lines.size()) ? lines[p] : 0)
                : c.file + " [[scene.platelet]] #" + std::to_string(p + 1) + " pos";
        std::ostringstream o;
        o << where << ": platelet id " << sc.state.id[p] << " at (" << sc.state.pos[p].x << ", " << sc.state.pos[p].y
          << ", " << sc.state.pos[p].z << ") um is not inside its container: a sphere lies " << worst
          << " um from the wall '" << w.name << "' (negative: beyond it); every sphere must be at least law r_min = "
          << gap << " um inside (container " << c.scene.container.type << ")";
        throw SceneError(o.str());
      }
    }
  }
}

}  // namespace

std::string check_poses_box(const Case& c, const Box& file_box) {
  const SceneConfig& s = c.scene;
  auto describe = [](Vec3 lo, Vec3 hi, const bool per[3]) {
    std::ostringstream o;
    o.precision(17);
    o << "lo (" << lo.x << ", " << lo.y << ", " << lo.z << ") hi (" << hi.x << ", " << hi.y << ", " << hi.z
      << ") periodic " << (per[0] ? "x" : "") << (per[1] ? "y" : "") << (per[2] ? "z" : "");
    return o.str();
  };
  const std::string file_text = describe(file_box.lo, file_box.hi, file_box.periodic);
  if (s.periodic.enabled) {
    const bool axes[3] = {s.periodic.axes[0], s.periodic.axes[1], s.periodic.axes[2]};
    bool same = true;
    for (int a = 0; a < 3; ++a) {
      const double L = (&file_box.hi.x)[a] - (&file_box.lo.x)[a];
      same = same && axes[a] == file_box.periodic[a] &&
             std::fabs((&s.periodic.lo.x)[a] - (&file_box.lo.x)[a]) <= 1e-12 * L &&
             std::fabs((&s.periodic.hi.x)[a] - (&file_box.hi.x)[a]) <= 1e-12 * L;
    }
    if (!same)
      throw SceneError(c.file + ": scene.periodic (" + describe(s.periodic.lo, s.periodic.hi, axes) +
                       ") disagrees with the box line of scene.poses_file " + s.poses_file + " (" + file_text +
                       "); make them equal, or remove one of them");
    return "scene.periodic, equal to the box line of " + s.poses_file;
  }
  if (s.container.type != "none")
    throw SceneError(c.file + ": scene.container.type = \"" + s.container.type + "\" but scene.poses_file " +
                     s.poses_file + " declares a periodic box (" + file_text +
                     "); a container takes no periodic box: remove the file's box line or use a periodic scene");
  return "the box line of scene.poses_file " + s.poses_file;
}

Scene build_scene(const Case& c, const PlateletTemplate& t) {
  Scene sc;
  std::vector<int> file_lines;
  const SceneConfig& s = c.scene;
  if (s.periodic.enabled) {
    sc.box_source = "scene.periodic";
    sc.box.lo = s.periodic.lo;
    sc.box.hi = s.periodic.hi;
    for (int a = 0; a < 3; ++a) sc.box.periodic[a] = s.periodic.axes[a];
  }
  sc.walls = make_container_walls(s.container);
  if (s.source == "random") {
    generate_random(c, t, sc);
  } else if (s.source == "stacks") {
    generate_stacks(c, t, sc);
  } else if (s.source == "file") {
    PosesFile f;
    try {
      f = read_poses_csv(s.poses_file);
    } catch (const SceneError&) {
      throw;
    } catch (const std::runtime_error& e) {
      throw SceneError(e.what());  // bad input: `claydem run` exits 2
    }
    file_lines = f.line;
    sc.state = f.state;
    // The poses are written for the frame of the template file (or of claydem's template.csv): carried into
    // the template's body frame so that every sphere lies where the two files put it.
    poses_from_file_frame(t, sc.state);
    if (f.box) {
      sc.box_source = check_poses_box(c, *f.box);
      sc.box = *f.box;
    }
    sc.requested = sc.state.count();
  } else if (s.source == "run") {
    sc.branch = load_branch_scene(c, hash_template(t), sc);  // host/branch.cpp
  } else {
    for (size_t i = 0; i < s.explicit_pos.size(); ++i) {
      // Listed poses are, like a poses file, in the template file's frame; the listed velocity is that of the
      // file frame's origin, so the centre of mass moves at v + omega x (R c).
      Vec3 x = s.explicit_pos[i];
      Quat q = s.explicit_quat[i];
      pose_from_file_frame(t, x, q);
      sc.state.add(x, q);
      sc.state.vel.back() = s.explicit_vel[i] + cross(s.explicit_omega[i], x - s.explicit_pos[i]);
      // World angular velocity to body angular momentum.
      const Vec3 wb = transpose_mul(rotation_matrix(q), s.explicit_omega[i]);
      sc.state.angmom.back() = {t.inertia.x * wb.x, t.inertia.y * wb.y, t.inertia.z * wb.z};
    }
    sc.requested = sc.state.count();
  }
  if (s.source == "file" || s.source == "explicit") check_inside_container(c, t, sc, file_lines);
  // Periodic boxes must hold the sphere-level reach three times so the minimum image is unique.
  const double sphere_reach = 2 * t.max_radius + c.law_shape.cutoff + c.neighbours.skin;
  for (int a = 0; a < 3; ++a)
    if (sc.box.periodic[a] && (&sc.box.hi.x)[a] - (&sc.box.lo.x)[a] < 3 * sphere_reach)
      throw SceneError(c.file + ": periodic box is shorter than 3 x the sphere reach (" + std::to_string(3 * sphere_reach) +
                       " um) along axis " + std::string(1, "xyz"[a]));
  double vol = scene_volume(s);
  if (sc.box.any_periodic()) {
    const Vec3 l = sc.box.length();
    vol = l.x * l.y * l.z;
  }
  const double vp = hexagon_prism_volume(c.platelet.diameter, c.platelet.thickness);
  sc.solid_fraction = vol > 0 ? sc.state.count() * vp / vol : 0;
  std::ostringstream os;
  os << sc.state.count() << " platelets (" << sc.state.count() * static_cast<long long>(t.count()) << " spheres)";
  if (vol > 0) os << ", solid fraction " << sc.solid_fraction;
  os << ", " << sc.walls.size() << " walls";
  if (sc.box.any_periodic()) {
    os << ", periodic box x [" << sc.box.lo.x << ", " << sc.box.hi.x << "] y [" << sc.box.lo.y << ", " << sc.box.hi.y
       << "] z [" << sc.box.lo.z << ", " << sc.box.hi.z << "] um (periodic " << (sc.box.periodic[0] ? "x" : "")
       << (sc.box.periodic[1] ? "y" : "") << (sc.box.periodic[2] ? "z" : "") << ") from " << sc.box_source;
  }
  sc.template_note = template_frame_note(t, c.template_file);
  // One line (it goes into the run's first output line and the header of case.resolved.toml). A template file's
  // frame, and what was done to the poses, is part of what the scene is; the generator's needs no word.
  if (!c.template_file.empty()) os << "; " << sc.template_note;
  if (sc.branch) os << "; from " << sc.branch->description;
  sc.summary = os.str();
  return sc;
}

BackendSetup backend_setup(const Case& c, const PlateletTemplate& t, const LawTable& law, const Scene& s,
                           int threads) {
  BackendSetup b;
  b.tmpl = t;
  b.law = law;
  b.box = s.box;
  b.walls = s.walls;
  b.neighbours = c.neighbours;
  b.threads = threads;
  return b;
}

}  // namespace claydem
