// The rigid sphere template shared by every platelet of a run. A sphere's world position is its platelet's
// pose applied to its template offset, so only the template (a few hundred spheres) is stored per sphere.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "claydem/force_law.hpp"
#include "claydem/vec.hpp"

namespace claydem {

// Generator parameters (case section [platelet]); lengths in um, density in g/cm^3 = pg/um^3.
struct TemplateParams {
  double diameter = 1.0;        // corner to corner of the hexagon
  double thickness = 0.04;      // = face sphere diameter
  double face_spacing = 0.032;  // triangular lattice spacing of the face spheres
  double edge_diameter = 0.02;  // edge sphere diameter
  double edge_spacing = 0.02;   // spacing of edge spheres along an edge
  double edge_stagger = 0.008;  // zig-zag: edge spheres alternate at z = +/- stagger
  double jitter = 0.008;        // max in-plane random displacement of interior face spheres
  std::uint64_t seed = 20220101;
  double density = 2.6;         // notional density of the solid hexagonal prism
  bool jitter_enabled = true;   // false gives the lattice-aligned template (for comparison only)
};

struct PlateletTemplate {
  // Per sphere, body frame, origin at the centre of mass, z along the platelet normal.
  std::vector<Vec3> offset;
  std::vector<double> radius;
  std::vector<unsigned char> kind;       // SphereKind
  std::vector<unsigned char> perimeter;  // 1 for face spheres on the lattice perimeter (never jittered)
  std::vector<Vec3> unjittered;          // lattice position before jitter (face spheres), = offset for edges

  double mass = 0;              // pg
  Vec3 inertia{0, 0, 0};        // principal moments in the body frame, pg um^2
  double thickness = 0;         // um, used for the face-to-face separation measure
  double bounding_radius = 0;   // max |offset| + radius
  double max_radius = 0;        // largest sphere radius
  std::string inertia_source;   // "prism" or "spheres"

  int count() const { return static_cast<int>(offset.size()); }
  int count_kind(unsigned char k) const {
    int n = 0;
    for (auto v : kind) n += (v == k);
    return n;
  }
};

// Builds the hexagonal kaolinite platelet of design section 2. Throws std::invalid_argument on impossible
// parameters (checked again, with file and key names, by the case reader).
PlateletTemplate make_hexagonal_platelet(const TemplateParams& p);

// Solid hexagonal prism: area * thickness.
double hexagon_prism_volume(double diameter, double thickness);

// Finishes a template read from outside (CSV): recentres on the sphere centroid, takes the mass given and
// the inertia of that mass spread over the sphere volumes, rotates into principal axes.
void finalize_external_template(PlateletTemplate& t, double mass);

}  // namespace claydem
