#include "claydem/platelet_template.hpp"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <string>

namespace claydem {

double hexagon_prism_volume(double diameter, double thickness) {
  const double R = 0.5 * diameter;
  return 1.5 * std::sqrt(3.0) * R * R * thickness;
}

namespace {
// One in-plane jitter draw: uniform in a disc of radius `jitter`, never exactly zero so every jittered
// sphere moves.
template <class Rng>
Vec3 jittered(Vec3 lattice, double jitter, Rng& rng) {
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  const double rad = jitter * std::sqrt(0.01 + 0.99 * uni(rng));
  const double ang = 2 * M_PI * uni(rng);
  return {lattice.x + rad * std::cos(ang), lattice.y + rad * std::sin(ang), lattice.z};
}
}  // namespace

PlateletTemplate make_hexagonal_platelet(const TemplateParams& p) {
  const double R = 0.5 * p.diameter;
  const double rf = 0.5 * p.thickness;
  const double re = 0.5 * p.edge_diameter;
  if (p.face_spacing <= 0 || p.thickness <= 0 || p.edge_diameter <= 0 || p.edge_spacing <= 0)
    throw std::invalid_argument("platelet: spacings and sizes must be positive");
  // Face lattice: a hexagonal patch of n rings, corners aligned with the platelet's corners, leaving room
  // for the edge spheres outside it.
  const int n = static_cast<int>(std::floor((R - p.edge_diameter - rf) / p.face_spacing + 1e-9));
  if (n < 1) throw std::invalid_argument("platelet: face_spacing too large for the diameter");
  if (p.jitter < 0 || p.jitter >= 0.5 * p.face_spacing)
    throw std::invalid_argument("platelet: jitter must be in [0, face_spacing/2) so no two spheres coincide");

  if (p.variants < 1 || p.variants > kMaxTemplateVariants)
    throw std::invalid_argument("platelet: variants must be in [1, " + std::to_string(kMaxTemplateVariants) + "]");

  PlateletTemplate t;
  std::mt19937_64 rng(p.seed);
  const double s = p.face_spacing;
  const bool jitter_on = p.jitter_enabled && p.jitter > 0;
  for (int q = -n; q <= n; ++q) {
    for (int r = -n; r <= n; ++r) {
      const int ring = std::max({std::abs(q), std::abs(r), std::abs(q + r)});
      if (ring > n) continue;
      Vec3 lattice{s * (q + 0.5 * r), s * (std::sqrt(3.0) / 2.0) * r, 0.0};
      const bool on_perimeter = ring == n;
      t.offset.push_back(!on_perimeter && jitter_on ? jittered(lattice, p.jitter, rng) : lattice);
      t.unjittered.push_back(lattice);
      t.radius.push_back(rf);
      t.kind.push_back(kFace);
      t.perimeter.push_back(on_perimeter ? 1 : 0);
    }
  }
  // Edge spheres: on the hexagon whose circumradius leaves their surfaces at the nominal outline, evenly
  // along each edge (never on a corner, so corners are not doubled), alternately above and below the
  // mid-plane.
  const double Re = R - re;
  const double edge_len = Re;  // a regular hexagon's side equals its circumradius
  const int per_edge = std::max(2, static_cast<int>(std::lround(edge_len / p.edge_spacing)));
  int idx = 0;
  for (int e = 0; e < 6; ++e) {
    const double a0 = e * M_PI / 3.0, a1 = (e + 1) * M_PI / 3.0;
    const Vec3 c0{Re * std::cos(a0), Re * std::sin(a0), 0}, c1{Re * std::cos(a1), Re * std::sin(a1), 0};
    for (int i = 0; i < per_edge; ++i, ++idx) {
      const double f = (i + 0.5) / per_edge;
      Vec3 pos = c0 + f * (c1 - c0);
      pos.z = (idx % 2 == 0 ? 1.0 : -1.0) * p.edge_stagger;
      t.offset.push_back(pos);
      t.unjittered.push_back(pos);
      t.radius.push_back(re);
      t.kind.push_back(kEdge);
      t.perimeter.push_back(0);
    }
  }
  // Further variants: the same lattice, each interior face sphere jittered again from its own stream
  // (variant 0 keeps the stream above, so variants = 1 is the single template).
  const int nt = t.count();
  t.variants = p.variants;
  t.offset.resize(static_cast<size_t>(nt) * p.variants);
  for (int v = 1; v < p.variants; ++v) {
    std::mt19937_64 rv(p.seed ^ (0x9E3779B97F4A7C15ULL * static_cast<std::uint64_t>(v)));
    Vec3* o = t.offset.data() + static_cast<size_t>(v) * nt;
    for (int i = 0; i < nt; ++i)
      o[i] = t.kind[i] == kFace && !t.perimeter[i] && jitter_on ? jittered(t.unjittered[i], p.jitter, rv) : t.offset[i];
  }
  // Mass and inertia of the solid prism of notional density (paper: 2.6 g/cm^3): the spheres' own volume
  // is not the platelet's, and the prism is what the paper's mass refers to. Its principal axes are the
  // body axes; the jitter moves the sphere centroid by < 1e-4 um, which we do not chase.
  t.mass = p.density * hexagon_prism_volume(p.diameter, p.thickness);
  t.inertia = {t.mass * (5.0 * R * R / 24.0 + p.thickness * p.thickness / 12.0),
               t.mass * (5.0 * R * R / 24.0 + p.thickness * p.thickness / 12.0),
               t.mass * (5.0 * R * R / 12.0)};
  t.inertia_source = "prism";
  t.thickness = p.thickness;
  for (size_t k = 0; k < t.offset.size(); ++k) {
    const int i = static_cast<int>(k % nt);
    t.bounding_radius = std::max(t.bounding_radius, norm(t.offset[k]) + t.radius[i]);
    t.max_radius = std::max(t.max_radius, t.radius[i]);
  }
  return t;
}

namespace {
// Below these the file's frame is taken as already centred (um) and principal (rad): the residue of writing a
// re-framed template with 17 digits, far below anything physical, so a re-import changes nothing.
constexpr double kKeepOriginUm = 1e-12;
constexpr double kKeepAxesRad = 1e-12;
// In-plane moments closer than this (relative to the largest) are treated as equal: any in-plane axes are
// principal, and the file's x projected into the plane is taken.
constexpr double kDegenerateMoments = 1e-9;
}  // namespace

void finalize_external_template(PlateletTemplate& t, double mass) {
  if (t.count() == 0) throw std::invalid_argument("template has no spheres");
  if (t.offset.size() != t.radius.size()) throw std::invalid_argument("external template: one variant only");
  t.variants = 1;
  double vol = 0;
  Eigen::Vector3d c = Eigen::Vector3d::Zero();
  for (int i = 0; i < t.count(); ++i) {
    const double v = 4.0 / 3.0 * M_PI * std::pow(t.radius[i], 3);
    vol += v;
    c += v * Eigen::Vector3d(t.offset[i].x, t.offset[i].y, t.offset[i].z);
  }
  c /= vol;
  if (c.norm() <= kKeepOriginUm) c.setZero();
  // Inertia about the centre of mass, in the file's axes.
  Eigen::Matrix3d I = Eigen::Matrix3d::Zero();
  for (int i = 0; i < t.count(); ++i) {
    const double v = 4.0 / 3.0 * M_PI * std::pow(t.radius[i], 3);
    const double mi = mass * v / vol;
    const Eigen::Vector3d r = Eigen::Vector3d(t.offset[i].x, t.offset[i].y, t.offset[i].z) - c;
    I += mi * (r.squaredNorm() * Eigen::Matrix3d::Identity() - r * r.transpose());
    I += Eigen::Matrix3d::Identity() * (0.4 * mi * t.radius[i] * t.radius[i]);
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(I);
  const Eigen::Vector3d lam = es.eigenvalues();  // ascending
  const Eigen::Matrix3d e = es.eigenvectors();
  // Body z: the axis of the largest moment (the platelet normal), signed towards the file's z. In-plane: the
  // two other eigenvectors, in whichever order and signs lie nearest the file's x and y; when their moments
  // are equal any in-plane pair is principal and the file's x projected into the plane is taken.
  Eigen::Vector3d z = e.col(2);
  if (z.z() < 0 || (z.z() == 0 && (z.x() < 0 || (z.x() == 0 && z.y() < 0)))) z = -z;
  Eigen::Vector3d x = e.col(0);
  if (lam(1) - lam(0) <= kDegenerateMoments * lam(2)) {
    Eigen::Vector3d ux = Eigen::Vector3d::UnitX() - z.x() * z;
    if (ux.norm() < 0.5) ux = Eigen::Vector3d::UnitY() - z.y() * z;
    x = ux.normalized();
  } else {
    const Eigen::Vector3d a = e.col(0), b = e.col(1);
    // Of +-a, +-b as x (y = z cross x), the one giving the largest trace, i.e. the smallest rotation.
    double best = -1e300;
    for (const Eigen::Vector3d& cand : {a, Eigen::Vector3d(-a), b, Eigen::Vector3d(-b)}) {
      const Eigen::Vector3d y = z.cross(cand);
      const double tr = cand.x() + y.y() + z.z();
      if (tr > best + 1e-15) {
        best = tr;
        x = cand;
      }
    }
  }
  Eigen::Matrix3d axes;  // columns: the body axes in the file's frame
  axes.col(0) = x;
  axes.col(2) = z;
  axes.col(1) = z.cross(x);
  const Eigen::AngleAxisd turn(axes);
  if (std::fabs(turn.angle()) <= kKeepAxesRad) axes.setIdentity();
  const Eigen::Matrix3d Ib = axes.transpose() * I * axes;
  double tmin = 1e300, tmax = -1e300, rface = 0;
  for (int i = 0; i < t.count(); ++i) {
    Eigen::Vector3d r(t.offset[i].x, t.offset[i].y, t.offset[i].z);
    const Eigen::Vector3d b = axes.isIdentity(0.0) ? Eigen::Vector3d(r - c) : Eigen::Vector3d(axes.transpose() * (r - c));
    t.offset[i] = {b.x(), b.y(), b.z()};
    if (t.kind[i] == kFace) {
      tmin = std::min(tmin, b.z() - t.radius[i]);
      tmax = std::max(tmax, b.z() + t.radius[i]);
      rface = std::max(rface, t.radius[i]);
    }
  }
  const Eigen::Quaterniond qa(axes);
  t.file_com = {c.x(), c.y(), c.z()};
  t.file_axes = axes.isIdentity(0.0) ? Quat{1, 0, 0, 0} : normalized(Quat{qa.w(), qa.x(), qa.y(), qa.z()});
  t.unjittered = t.offset;
  t.perimeter.assign(t.count(), 0);
  t.mass = mass;
  t.inertia = {Ib(0, 0), Ib(1, 1), Ib(2, 2)};
  t.inertia_source = "spheres";
  t.thickness = tmax > tmin ? tmax - tmin : 2 * rface;
  t.bounding_radius = t.max_radius = 0;
  for (int i = 0; i < t.count(); ++i) {
    t.bounding_radius = std::max(t.bounding_radius, norm(t.offset[i]) + t.radius[i]);
    t.max_radius = std::max(t.max_radius, t.radius[i]);
  }
}

}  // namespace claydem
