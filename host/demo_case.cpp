// The embedded demo case. Keep identical to cases/demo/demo.toml (a test checks).
#include "case.hpp"

namespace claydem {
const char* demo_case_text() {
  return R"CLAYDEM_CASE(# claydem demo case: a few dozen platelets settling in a small cylinder.
# Units: um, pg, us, nN, kPa, fJ (design section 1). This file is embedded in the binary: `claydem run`.
[run]
name = "demo"
seed = 7

[platelet]
diameter = 1.0
thickness = 0.04

[law]
alpha = 6
beta = 5
k = 1000.0
r_logistic = 0.004
cutoff = 0.010

# Paper case B ('acidic', Table 1) as cases/paper/laws/B.toml was fitted at commit 2edf721 (one shared
# template, jitter 0.008 um); not refitted for the current 16-variant template (ebc163d), so it differs from
# today's cases/paper/laws/B.toml (`claydem calibrate --targets B`, docs/CALIBRATION.md).
[law.FF]
A = 2.13080344907
B = 0.0946765858885
ell = 0.00221902695853
[law.EF]
A = 0.728932148678
B = 0
ell = 0.00246944594911
[law.EE]
A = 2.12665795932
B = 0.0831470131774
ell = 0.00211309358425
[law.FW]
A = 0.395830749755
B = 0.0131430525408
ell = 0.00193416516431
[law.EW]
A = 0.298598112878
B = 0
ell = 0.002

[scene]
source = "random"
platelets = 36
min_separation = 0.02

[scene.container]
type = "cylinder"
diameter = 3.0
height = 4.0

[physics]
gravity = 1e-5

# Speed options (state them; docs/EXPERIMENT.md): gravity x4000 (weight 2.7e-3 nN, < 1/15 of the smallest
# barrier force of this law), a drag of x0.95 every 0.04 us (viscous 1.28 /us; the paper: x0.99 every 100 us),
# so platelets sink at ~0.03 um/us (arithmetic: g x 4000 / 1.28); time step explicit: 5e-5 us, x8 while
# settling (chosen when the automatic estimate still took the outer zero of the FF curve, fixed in f73cc21).
[speed]
gravity_factor = 4000.0

[time]
dt = 5e-5

[checkpoint]
interval_seconds = 60

[[stages]]
type = "settle"
name = "settle"
max_time = 120.0
check_interval = 1.0
scale_factor = 0.95
scale_interval = 0.04
dt_scale = 8.0
ke_per_platelet = 2e-7
max_speed = 3e-3
window = 3

[output]
series_interval = 5.0
progress_seconds = 10.0
)CLAYDEM_CASE";
}
}  // namespace claydem
