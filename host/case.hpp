// A case: everything a run needs, in the units of design section 1 (um, pg, us, nN, kPa, fJ).
// Each scene declares its components; absent components are not built.
#pragma once
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "analysis/analysis_config.hpp"
#include "claydem/backend.hpp"
#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

struct ContainerConfig {
  std::string type = "none";  // "none", "cylinder", "box"
  double diameter = 10.0;     // um (cylinder)
  double height = 20.0;       // um (cylinder and box: bottom platen at z=0, top platen at z=height)
  double width = 10.0;        // um (box: side walls at x,y = +/- width/2)
  bool top_platen = true;
};

struct PeriodicConfig {
  bool enabled = false;
  std::array<bool, 3> axes{true, true, true};
  Vec3 lo{0, 0, 0}, hi{0, 0, 0};
};

struct SceneConfig {
  // "random": generate in the container (or periodic box); "stacks": columns of parallel platelets in a
  // periodic box; "file": poses CSV; "explicit": platelets listed in the case; "run": the state of
  // another run (host/branch.hpp).
  std::string source = "random";
  int platelets = 0;                 // target count (0: use solid_fraction)
  double solid_fraction = 0;         // target (0: use platelets)
  double min_separation = 0.004;     // um, generation: no sphere pair of different platelets closer
  double stack_gap = 0.002;          // um, "stacks": FF separation
  int stack_height = 0;              // "stacks": platelets per column
  std::string poses_file;            // "file"
  std::string from;                  // "run": a run directory, restart point or snapshot (host/branch.hpp)
  std::string from_point;            // "run" with a run directory: "checkpoint" or a stage/target end name
  std::vector<Vec3> explicit_pos;    // "explicit"
  std::vector<Quat> explicit_quat;
  std::vector<Vec3> explicit_vel;
  std::vector<Vec3> explicit_omega;  // world-frame angular velocity, rad/us
  ContainerConfig container;
  PeriodicConfig periodic;
};

struct TimeStepConfig {
  std::optional<double> dt;      // us; absent: automatic
  double factor = 0.2;           // safety factor of the automatic step
  double contacts = 6;           // Z: contacts assumed to load one platelet at once
};

// Speed options (design section 4). Every one is written into the resolved case and every output.
struct SpeedOptions {
  double density_scale = 1.0;  // multiplies mass and inertia
  double gravity_factor = 1.0; // multiplies g
  // speed.preset: "" (none), "reference", "production" or "quick" (host/stages/presets.cpp). A preset fills
  // in the speed keys a case leaves out; keys the case gives win.
  std::string preset;
};

// The servo.filter default (contact periods); docs/speed-accuracy.md, "The servo's stress filter".
inline constexpr double kDefaultServoFilter = 20;

struct StageConfig {
  std::string name;
  std::string type = "settle";          // a registered stage type (host/stages/stage_type.hpp): settle, compress
  double max_time = 0;                  // us, hard limit on the stage's simulated time (compress: per target)
  double check_interval = 1.0;          // us between criterion checks
  // Settling: velocities scaled by `scale_factor` every `scale_interval` (paper: 0.99 every 100 us).
  double scale_factor = 0.99;
  double scale_interval = 100.0;
  double local_damping = 0.0;
  double viscous_damping = 0.0;
  bool gravity = true;
  // Settled (host/stages/settle_criterion.hpp) when, for `window` consecutive checks: the kinetic energy per
  // platelet and the largest platelet speed are below these, the unbalanced-force ratio is below
  // `unbalanced` (the field shared with compress), every platelet is supported (connected through contacts to
  // a wall; only while gravity acts and there are walls), and at least `min_time` has passed (< 0: derived,
  // the time a lone platelet needs to fall the mean platelet spacing under the stage's gravity and drag).
  double ke_per_platelet = 1e-9;  // fJ
  double max_speed = 1e-4;        // um/us
  int window = 3;
  bool supported = true;
  double min_time = -1;           // us; < 0: derived from the geometry (settle_min_time)
  double dt_scale = 1.0;          // speed option: this stage's step = dt_scale x the case's dt
  // Compression ("compress"): the servo drives the top platen to each target of `programme` in turn. A target
  // is in equilibrium when |sigma_top - target| <= tolerance * target and the unbalanced-force ratio is below
  // `unbalanced` for `consecutive` checks in a row.
  std::vector<double> programme;  // kPa, from `targets` or sigma_start * ratio^k to sigma_end
  double tolerance = 0.02;        // relative stress tolerance
  double unbalanced = 0.01;       // unbalanced-force ratio threshold
  int consecutive = 5;            // checks in a row
  double servo_alpha = 0.5;       // gain G = alpha * A_platelet / (k_FF * dt)   (um/us per kPa)
  double servo_speed_fraction = 0.1;  // speed limit v_max = fraction * s0 / T_c, T_c = 2 pi sqrt(m / k_FF)
  double servo_inertial_cap = 0;  // > 0: also v_max <= cap * H * sqrt(target / rho) / d (inertial number)
  int servo_interval = 20;        // steps between servo updates
  double servo_band = 0.5;        // within band * target the platen slows in proportion to the error
  double servo_filter = kDefaultServoFilter;  // the servo's stress filter time constant, in contact periods (0: off)
  // Before its first target, a compress stage lowers the top platen (touching nothing) to the top of the
  // sediment plus approach_gap, so no time is spent on free travel. 0 disables.
  double approach_gap = 0.02;     // um
};

// Fidelity thresholds: crossing one prints a warning and writes it into fidelity.txt (design section 4).
struct FidelityConfig {
  double impact_barrier_ratio = 0.5;  // warn when the largest platelet KE while settling exceeds this x barrier
  double inertial_number = 1e-3;      // warn when the inertial number while loading exceeds this
  bool barriers = true;               // false: skip the barrier scan (a few seconds; tests)
};

// Checkpoints of the whole state (host/checkpoint.hpp).
struct CheckpointConfig {
  double interval_seconds = 600;  // wall-clock seconds between checkpoints (0: only at stage ends and on stop)
  // true: the neighbour lists are rebuilt (and re-sorted) at every check, so the trajectory cannot depend on
  // where a checkpoint fell; with a fixed thread count a resumed CPU run is bitwise identical to an
  // uninterrupted one. false: a little faster; a resume then agrees only to round-off.
  bool exact_resume = true;
};

struct OutputConfig {
  double series_interval = 10.0;     // us of simulated time between series rows
  double snapshot_interval = 0;      // us; 0: snapshots at stage ends only
  double progress_seconds = 5.0;     // wall-clock seconds between progress lines (and heartbeats between checks)
  long long heartbeat_steps = 500;   // settle: chunks end at least every this many steps, for the heartbeat (0: off)
  bool hdf5 = true;
  bool xdmf_spheres = false;         // snapshots (and run.xdmf) also hold every sphere (781 per platelet)
};

struct Case {
  std::string file;          // where it came from ("<embedded demo>" for the default)
  std::string name = "case";
  std::uint64_t seed = 1;
  TemplateParams platelet;
  std::string template_file;  // optional CSV template instead of the generator
  double template_mass = 0;   // pg, mass for a CSV template (0: density * prism volume of [platelet])
  LawShape law_shape;
  std::array<LawClassParams, kNumLawClasses> law{};
  SceneConfig scene;
  double gravity = 1e-5;      // um/us^2 (10 m/s^2)
  SpeedOptions speed;
  TimeStepConfig time;
  NeighbourParams neighbours;
  std::vector<StageConfig> stages;
  OutputConfig output;
  FidelityConfig fidelity;
  CheckpointConfig checkpoint;
  AnalysisConfig analysis;   // [analysis], read by host/analysis/analysis_config.cpp
  // [backend]: which backend and how it computes (backend.name, backend.law, backend.<backend>.<mode>; the modes
  // come from the registry, include/claydem/backend_registry.hpp). Environment variables that override them
  // (CLAYDEM_GPU_*, CLAYDEM_CPU_*) are applied when the case is read and listed in backend.environment.
  BackendOptions backend;
  std::vector<std::string> backend_environment;  // e.g. "CLAYDEM_GPU_PATH=rigid -> backend.cuda.path = \"rigid\""
  std::string resolved_toml;  // the case as understood, with every default filled in
  // The resolved case without [backend]: what the checkpoint's case hash covers, so a run may resume on another
  // backend or in another mode.
  std::string resolved_physics_toml;
};

// Sets backend.name (RunOptions::backend, `--backend`) and rewrites resolved_toml to say so.
void set_backend_name(Case& c, const std::string& name);

// Reads and validates a case file; throws CaseError naming file, key and range.
Case read_case_file(const std::string& path);
Case read_case_string(const std::string& text, const std::string& name_for_messages);
// Applies "section.key=value" overrides (TOML syntax for the value) before validation.
Case read_case_file(const std::string& path, const std::vector<std::string>& overrides);
Case read_case_string(const std::string& text, const std::string& name_for_messages,
                      const std::vector<std::string>& overrides);

// The keys that name files: read_case_* resolves them against the case file's folder, and a resume compares
// them by the file they name (host/checkpoint.cpp).
inline constexpr std::array<const char*, 3> kCaseFileKeys = {"platelet.template_file", "scene.poses_file", "scene.from"};

// The embedded demo case (also shipped as cases/demo/demo.toml).
const char* demo_case_text();

LawTable make_law_table(const Case& c);
// The [law] keys with the ranges every reader of a law applies (a case, and the calibration reading back its
// fragments): the shape (exponents, logistic, cutoff, clamp) and the per-class A, B, ell (ell below `cutoff`).
class CaseReader;
LawShape read_law_shape(const CaseReader& r);
std::array<LawClassParams, kNumLawClasses> read_law_classes(const CaseReader& r, double cutoff);
PlateletTemplate make_template(const Case& c);

}  // namespace claydem
