// Automatic time step. The stiffest mode is two face-to-face platelets pressed together: the platelet-level
// stiffness k_FF = -dF/ds is measured with the actual template and law at s = 0.75 s0 (s0: the platelet-level
// equilibrium, the closest zero of the FF force curve), i.e. already compressed past equilibrium as under
// high load. With Z contacts acting on one platelet at once,
//     dt = factor * 2 sqrt(m / (Z k_FF))
// (2 sqrt(m/k) is the stability limit of velocity Verlet for one spring; rotation about an in-plane axis has
// the same frequency for a uniformly loaded face, since k_rot / I = k / m for a uniform plate).
#pragma once
#include "case.hpp"
#include "claydem/platelet_template.hpp"

namespace claydem {

struct TimeStepEstimate {
  double dt = 0;          // us
  double s0 = 0;          // um, platelet-level FF equilibrium separation (0 if none found)
  double stiffness = 0;   // nN/um, platelet-level FF stiffness at 0.75 s0
  double critical = 0;    // us, 2 sqrt(m / (Z k))
  bool automatic = true;
};

// FF force on the upper of two parallel platelets (positive = repulsive) at separation s.
double ff_platelet_force(const PlateletTemplate& t, const LawTable& law, double s);

// Platelet-level FF equilibrium s0 (the closest zero: scanning outwards from the close-range repulsion, so a
// long-range hump's outer zero is never taken) and the stiffness k_ff = -dF/ds at 0.75 s0.
void ff_equilibrium(const PlateletTemplate& t, const LawTable& law, double& s0, double& k_ff);

TimeStepEstimate estimate_time_step(const Case& c, const PlateletTemplate& t, const LawTable& law);

}  // namespace claydem
