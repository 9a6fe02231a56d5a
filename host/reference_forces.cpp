#include "reference_forces.hpp"

#include <cmath>

namespace claydem {

namespace {
Vec3 min_img(Vec3 d, const Box& box) {
  const Vec3 L = box.length();
  return {min_image(d.x, box.periodic[0], L.x), min_image(d.y, box.periodic[1], L.y),
          min_image(d.z, box.periodic[2], L.z)};
}
}  // namespace

ReferenceForces reference_forces(const PlateletTemplate& t, const LawTable& law, const PlateletState& s,
                                 const Box& box, const std::vector<Wall>& walls) {
  const int nP = s.count(), nt = t.count();
  ReferenceForces out;
  out.force.assign(nP, {0, 0, 0});
  out.torque.assign(nP, {0, 0, 0});
  out.wall_force.assign(walls.size(), {0, 0, 0});
  std::vector<std::vector<Vec3>> lever(nP, std::vector<Vec3>(nt));
  for (int p = 0; p < nP; ++p) {
    const Mat3 R = rotation_matrix(s.quat[p]);
    const Vec3* off = t.offsets_of_platelet(s.id[p]);
    for (int i = 0; i < nt; ++i) lever[p][i] = R * off[i];
  }
  const double cut = law.shape.cutoff;
  for (int p = 0; p < nP; ++p)
    for (int q = p + 1; q < nP; ++q) {
      const Vec3 dc = min_img(s.pos[p] - s.pos[q], box);
      if (norm(dc) > 2 * t.bounding_radius + cut) continue;  // exact: no sphere pair can be in range
      for (int i = 0; i < nt; ++i)
        for (int j = 0; j < nt; ++j) {
          const Vec3 d = dc + lever[p][i] - lever[q][j];
          const double dist = norm(d);
          const double r = dist - t.radius[i] - t.radius[j];
          if (r >= cut) continue;
          const int cls = pair_class(t.kind[i], t.kind[j]);
          const double f = law_force(law.cls[cls], law.shape, r);
          out.energy += law_energy(law.cls[cls], law.shape, r);
          ++out.pairs;
          ++out.class_pairs[cls];
          const Vec3 g = (f / dist) * d;
          out.force[p] += g;
          out.torque[p] += cross(lever[p][i], g);
          out.force[q] -= g;
          out.torque[q] -= cross(lever[q][j], g);
        }
    }
  for (size_t w = 0; w < walls.size(); ++w)
    for (int p = 0; p < nP; ++p)
      for (int i = 0; i < nt; ++i) {
        Vec3 dir;
        const double r = wall_separation(static_cast<int>(walls[w].type), walls[w].point, walls[w].normal,
                                         walls[w].radius, s.pos[p] + lever[p][i], t.radius[i], dir);
        if (r >= cut) continue;
        const int cls = wall_class(t.kind[i]);
        const double f = law_force(law.cls[cls], law.shape, r);
        out.energy += law_energy(law.cls[cls], law.shape, r);
        ++out.class_pairs[cls];
        const Vec3 g = f * dir;
        out.force[p] += g;
        out.torque[p] += cross(lever[p][i], g);
        out.wall_force[w] -= g;
      }
  return out;
}

PairProbe probe_pair(const PlateletTemplate& t, const LawTable& law, Vec3 xa, Quat qa, Vec3 xb, Quat qb,
                     int variant_a, int variant_b) {
  PlateletState s;
  s.add(xa, qa);
  s.add(xb, qb);
  s.id = {variant_a, variant_b};  // ids only select the variants here
  const ReferenceForces r = reference_forces(t, law, s, Box{}, {});
  return {r.force[1], r.torque[1], r.energy, r.pairs};
}

PairProbe probe_wall(const PlateletTemplate& t, const LawTable& law, Vec3 x, Quat q, const std::vector<Wall>& walls,
                     int variant) {
  PlateletState s;
  s.add(x, q);
  s.id = {variant};
  const ReferenceForces r = reference_forces(t, law, s, Box{}, walls);
  return {r.force[0], r.torque[0], r.energy, r.class_pairs[3] + r.class_pairs[4]};
}

}  // namespace claydem
