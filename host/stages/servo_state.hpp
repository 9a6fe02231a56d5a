// The platen servo's memory between updates and checks (host/stages/servo.hpp). It lives in RunProgress, so a
// checkpoint holds it and a branch from a restart point continues it; ServoController works on it.
#pragma once

#include <limits>

namespace claydem {

struct ServoState {
  double speed = 0;      // um/us, the platen's speed (positive = into the sample)
  double stiffness = 0;  // nN/um, the platen's contact tangent stiffness at the last update
  double vmax = 0;       // um/us, the speed limit at the last update
  // The sample's stiffness measured between checks (nN/um; < 0: none yet), and the platen position and
  // stress at the last check.
  double ks = -1, z_prev = 0, sigma_prev = 0;
  // kPa, the platen stress low-pass filtered over the servo updates (the servo's input; NaN: none yet, the next
  // update starts the filter from its stress).
  double sigma_filtered = std::numeric_limits<double>::quiet_NaN();
  // A new stage: no sample stiffness measured yet (every stage starts so, whatever its type).
  void new_stage() {
    ks = -1;
    z_prev = 0;
    new_target();
  }
  // A new target: the filter restarts from the first stress of the target.
  void new_target() { sigma_filtered = std::numeric_limits<double>::quiet_NaN(); }
};

}  // namespace claydem
