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

# Provisional strengths (FF near F_A = -10 nN at r0 = 0.002 um, B = 0) until cases/paper holds calibrated values.
[law.FF]
A = 0.45
B = 0.0
ell = 0.0024
[law.EF]
A = 0.05
ell = 0.0024
[law.EE]
A = 0.05
ell = 0.0024
[law.FW]
A = 0.45
ell = 0.0024
[law.EW]
A = 0.05
ell = 0.0024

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

[speed]
gravity_factor = 1e4

[[stages]]
type = "settle"
name = "settle"
max_time = 20.0
check_interval = 1.0
scale_factor = 0.99
scale_interval = 1.0

[output]
series_interval = 5.0
progress_seconds = 5.0
)CLAYDEM_CASE";
}
}  // namespace claydem
