// The fidelity report (design section 4): do the speed options change the physics?
//
// Barriers. For each platelet class (FF, EF, EE) the platelet-level force curve F(g) of the idealised
// configuration (FF: parallel, face over face, twisted 0.3217 rad; EF: one platelet edge-on, perpendicular,
// over the middle of the other's face; EE: coplanar, flat edges parallel) is scanned inwards from beyond the
// cutoff. The long-range barrier is the repulsive hump met before the attractive well; its energy is
// the integral of F over the hump (fJ), independent of where the separation is measured from. Classes whose
// curve has no repulsive hump (B = 0, or too small to beat the attraction) have no barrier, and say so.
// During settling the largest platelet kinetic energy (upper bound of any impact energy; uses the scaled mass)
// is compared with the smallest barrier. During loading the inertial number I = (|v_platen| / H) d
// sqrt(rho / sigma_target) is tracked (d platelet diameter, rho the scaled solid density).
#pragma once
#include <string>
#include <vector>

#include "case.hpp"
#include "checkpoint.hpp"
#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"

namespace claydem {

struct ClassBarrier {
  std::string cls;            // "FF", "EF", "EE"
  bool has_barrier = false;
  double peak_force = 0;      // nN, top of the hump
  double energy = 0;          // fJ, area under the hump
  double well_force = 0;      // nN, the attractive minimum (most negative F)
};

struct LawBarriers {
  std::vector<ClassBarrier> classes;
  int smallest = -1;          // index into classes of the smallest barrier (-1: none anywhere)
  double smallest_energy() const { return smallest >= 0 ? classes[smallest].energy : 0.0; }
  std::string describe() const;  // one line per class
};

// Platelet-level normal force (nN, > 0 repulsive) on b in the idealised configuration of class `cls`
// ("FF", "EF", "EE") at surface gap g (um) along the approach axis.
double idealised_platelet_force(const PlateletTemplate& t, const LawTable& law, const std::string& cls, double g);

LawBarriers law_barriers(const PlateletTemplate& t, const LawTable& law, int samples = 120);

// The fidelity report's lines on a settle stage's criterion (stages/settle_criterion.hpp) and its outcome in
// `results`: an ERROR when the stage was reported settled before the derived fall time (possible only with a
// min_time below it) or could never settle (max_time below its minimum time).
std::string settle_criterion_report(const Case& c, const StageConfig& st, int platelets, int walls,
                                    const std::vector<StageResult>& results);

double inertial_number(double platen_speed, double height, double diameter, double rho, double sigma);
// Whether an inertial number passes the fidelity threshold. A servo whose inertial cap equals the threshold (the
// reference preset's 1e-3) moves the platen at exactly the capped speed, and I recomputed from that speed lands
// within a few ulps either side of the threshold: a relative margin of 1e-9 keeps that rounding from warning.
bool inertial_number_exceeds(double inertial, double threshold);

}  // namespace claydem
