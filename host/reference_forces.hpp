// The obviously-correct oracle: all sphere pairs of different platelets, summed in double, no lists, no
// cells, no broad phase. Tests compare every backend against it; calibration and the time-step estimate use
// it for two-platelet probes. O(N^2): only for small systems.
#pragma once
#include <vector>

#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

struct ReferenceForces {
  std::vector<Vec3> force, torque;  // per platelet
  std::vector<Vec3> wall_force;     // on each wall, by the platelets
  double energy = 0;                // fJ
  long long pairs = 0;              // interacting sphere pairs (platelet-platelet)
  long long class_pairs[kNumLawClasses] = {0, 0, 0, 0, 0};
};

ReferenceForces reference_forces(const PlateletTemplate& t, const LawTable& law, const PlateletState& s,
                                 const Box& box, const std::vector<Wall>& walls);

// Force and torque on platelet b from platelet a (two platelets in free space) using template variants
// variant_a and variant_b (by default two different ones, like two platelets of ids 0 and 1).
struct PairProbe {
  Vec3 force_on_b, torque_on_b;
  double energy;
  long long pairs;
};
PairProbe probe_pair(const PlateletTemplate& t, const LawTable& law, Vec3 xa, Quat qa, Vec3 xb, Quat qb,
                     int variant_a = 0, int variant_b = 1);

// Force on one platelet from a set of walls.
PairProbe probe_wall(const PlateletTemplate& t, const LawTable& law, Vec3 x, Quat q, const std::vector<Wall>& walls,
                     int variant = 0);

}  // namespace claydem
