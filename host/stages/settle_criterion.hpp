// When a settle stage has settled (issue 11): a settled sediment, not only a slow one. A sample at rest before
// its fall is slow too, so besides kinetic energy and speed the criterion asks for mechanical equilibrium:
//  - the unbalanced-force ratio (sum |net force| / sum |contact force|, StepReport::unbalanced_ratio) below
//    `unbalanced`;
//  - every platelet supported: connected through a chain of platelet-platelet contacts (some sphere pair
//    closer than the law's cutoff, found geometrically by analyze()) to a platelet that touches a wall. A
//    falling cluster touches no wall, so it is not supported however tight it is. Checked only while gravity
//    acts (stage gravity on, gravity x gravity_factor > 0) and the scene has walls; computed on the host at
//    checks where every other condition already holds, so it costs nothing while the sample is moving;
//  - at least `min_time` of the stage simulated. Absent, it is derived from the geometry: the time a lone
//    platelet starting at rest needs to fall the mean platelet spacing (V / N)^(1/3) under the stage's
//    gravity (g x gravity_factor x (1 - local_damping)) against the stage's drag (-ln(scale_factor) /
//    scale_interval + viscous_damping). Before that, gravity has not yet moved a platelet to its neighbour,
//    so a criterion met earlier was met before the physics of settling happened; the fidelity report names
//    it as an error (when a case sets min_time below the derived value).
#pragma once
#include <utility>
#include <vector>

#include "case.hpp"

namespace claydem {

struct AnalysisResult;

// Linear drag (1/us) of a settle stage: the periodic velocity scaling as a rate plus the viscous damping.
double settle_drag(const StageConfig& st);
// Time (us) a body at rest needs to fall `distance` (um) under the constant acceleration g (um/us^2) against
// the linear drag c (1/us): z(t) = (g / c) (t - (1 - exp(-c t)) / c) = distance. Infinite when g <= 0.
double fall_time(double distance, double g, double drag);
// (V / N)^(1/3) of the scene's container or periodic box; 0 when the scene declares no volume.
double mean_platelet_spacing(const SceneConfig& s, int platelets);
// The derived minimum settling time (us): fall_time over the mean spacing, 0 when the stage has no gravity
// or the scene no volume (then the fall is not what the stage waits for).
double derived_settle_min_time(const Case& c, const StageConfig& st, int platelets);
// The minimum the stage uses: min_time when the case gives it, else the derived one.
double settle_min_time(const Case& c, const StageConfig& st, int platelets);
// Whether the support condition applies: gravity acts in this stage and there are walls to rest on.
bool support_required(const Case& c, const StageConfig& st, int walls);
// Platelets not connected through `contacts` (pairs of platelet indices) to a platelet with touches_wall set.
int unsupported_platelets(int platelets, const std::vector<std::pair<int, int>>& contacts,
                          const std::vector<bool>& touches_wall);
int unsupported_platelets(const AnalysisResult& a);

}  // namespace claydem
