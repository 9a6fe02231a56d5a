#include "case.hpp"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>

#include "case_reader.hpp"
#include "claydem/backend_registry.hpp"
#include "analysis/analysis_io.hpp"
#include "config_io.hpp"
#include "stages/presets.hpp"
#include "stages/stage_config.hpp"

namespace claydem {

namespace {

constexpr double kBig = 1e12;

void read_platelet(const CaseReader& r, Case& c) {
  r.section("platelet");
  TemplateParams& p = c.platelet;
  p.diameter = r.number("platelet.diameter", 1.0, 0.05, 20.0, "um", true);
  p.thickness = r.number("platelet.thickness", 0.04, 0.001, 1.0, "um (= face sphere diameter)", true);
  p.face_spacing = r.number("platelet.face_spacing", 0.032, 0.2 * p.thickness, 10 * p.thickness, "um");
  p.edge_diameter = r.number("platelet.edge_diameter", 0.02, 0.1 * p.thickness, p.thickness, "um");
  p.edge_spacing = r.number("platelet.edge_spacing", 0.02, 0.25 * p.edge_diameter, 10 * p.edge_diameter, "um");
  p.edge_stagger = r.number("platelet.edge_stagger", 0.008, 0.0, 0.5 * p.thickness, "um");
  p.jitter = r.number("platelet.jitter", 0.015, 0.0, 0.5 * p.face_spacing, "um (less than face_spacing/2)", false, true);
  p.jitter_enabled = r.boolean("platelet.jitter_enabled", true);
  p.variants = static_cast<int>(r.integer("platelet.variants", 16, 1, kMaxTemplateVariants));
  p.seed = static_cast<std::uint64_t>(r.integer("platelet.seed", 20220101, 0, (1LL << 62)));
  // Density in g/cm^3 = pg/um^3: a value in kg/m^3 (2600) is the usual slip, so name the unit.
  p.density = r.number("platelet.density", 2.6, 0.1, 25.0,
                       "g/cm^3 (= pg/um^3; 2.6 g/cm^3 is written 2.6, not 2600)", true);
  c.template_file = r.string("platelet.template_file", std::string());
  c.template_mass = r.number("platelet.template_mass", 0.0, 0.0, 1e6, "pg");
  if (p.edge_diameter + p.thickness >= 0.5 * p.diameter)
    r.fail("platelet.diameter", "= " + fmt_num(p.diameter) + " leaves no room for face spheres; must exceed 2*(edge_diameter + thickness)");
}

}  // namespace

LawShape read_law_shape(const CaseReader& r) {
  r.section("law");
  LawShape s;
  s.alpha = static_cast<int>(r.integer("law.alpha", 6, 2, 24));
  s.beta = static_cast<int>(r.integer("law.beta", 5, 1, 23));
  if (s.beta >= s.alpha) r.fail("law.beta", "= " + std::to_string(s.beta) + " must be smaller than law.alpha = " + std::to_string(s.alpha));
  s.k = r.number("law.k", 1000.0, 1.0, 1e6, "1/um", true);
  s.r_logistic = r.number("law.r_logistic", 0.004, 0.0, 1.0, "um", true);
  s.cutoff = r.number("law.cutoff", 0.010, 0.0, 0.2, "um (surface separation)", true);
  s.r_min = r.number("law.r_min", 2e-4, 1e-7, 0.5 * s.cutoff, "um (separation clamp)");
  return s;
}

std::array<LawClassParams, kNumLawClasses> read_law_classes(const CaseReader& r, double cutoff) {
  std::array<LawClassParams, kNumLawClasses> law{};
  for (int k = 0; k < kNumLawClasses; ++k) {
    const std::string sec = std::string("law.") + kLawClassNames[k];
    r.section(sec);
    LawClassParams& p = law[k];
    p.A = r.number(sec + ".A", std::nullopt, 0.0, 1e9, "nN", true);
    p.B = r.number(sec + ".B", 0.0, 0.0, 1e9, "nN");
    p.ell = r.number(sec + ".ell", std::nullopt, 1e-6, cutoff, "um (length scale, below the cutoff)", true);
  }
  return law;
}

namespace {

void read_law(const CaseReader& r, Case& c) {
  c.law_shape = read_law_shape(r);
  c.law = read_law_classes(r, c.law_shape.cutoff);
}

// The environment variables that once chose backend modes inside the backends: read here, once, as overrides of
// the case's [backend] keys, so that case.resolved.toml holds the modes that ran and backend.environment says
// which variables set them. Nothing else reads them.
void apply_backend_environment(toml::table& root, const std::string& file, std::vector<std::string>& notes) {
  toml::table* b = root["backend"].as_table();
  if (!root.contains("backend")) {
    root.insert("backend", toml::table{});
    b = root["backend"].as_table();
  }
  if (!b) return;  // not a table: the reader reports it
  auto set = [&](const char* var, const std::string& path, toml::node&& value, const std::string& shown) {
    toml::table* t = b;
    const auto dot = path.find('.');
    if (dot != std::string::npos) {
      const std::string sub = path.substr(0, dot);
      if (!t->contains(sub)) t->insert(sub, toml::table{});
      t = (*t)[sub].as_table();
      if (!t) return;
    }
    t->insert_or_assign(dot == std::string::npos ? path : path.substr(dot + 1), std::move(value));
    const char* v = std::getenv(var);
    notes.push_back(std::string(var) + "=" + (v ? v : "") + " -> backend." + path + " = " + shown);
  };
  auto value_of = [&](const char* var, std::initializer_list<const char*> allowed) -> std::optional<std::string> {
    const char* v = std::getenv(var);
    if (!v) return std::nullopt;
    std::string list;
    for (const char* a : allowed) {
      if (std::string(v) == a) return std::string(v);
      list += (list.empty() ? "" : ", ") + std::string(a);
    }
    throw CaseError(file + ": environment variable " + var + " (overrides backend keys) must be one of " + list +
                    ", got '" + v + "'");
  };
  auto str = [&](const char* var, const std::string& path, std::initializer_list<const char*> allowed) {
    if (auto v = value_of(var, allowed)) set(var, path, toml::value<std::string>(*v), "\"" + *v + "\"");
  };
  str("CLAYDEM_GPU_PRECISION", "cuda.precision", {"double", "mixed"});
  str("CLAYDEM_GPU_REDUCTION", "cuda.reduction", {"fixed", "atomic"});
  str("CLAYDEM_GPU_PATH", "cuda.path", {"rigid", "sphere"});
  str("CLAYDEM_GPU_ROWS", "cuda.rows", {"plain", "prefetch", "entries"});
  str("CLAYDEM_GPU_SKIN", "cuda.skin", {"adapt", "cost", "case"});
  str("CLAYDEM_GPU_SKIN_LIMIT", "cuda.skin_limit", {"8", "16", "32"});
  str("CLAYDEM_GPU_PAIR_SKIN", "cuda.pair_skin", {"1", "2", "4", "8"});
  str("CLAYDEM_GPU_NARROW", "cuda.narrow", {"stash", "search"});
  str("CLAYDEM_GPU_STEP", "cuda.step", {"fused", "split"});
  str("CLAYDEM_GPU_ROW_ORDER", "cuda.row_order", {"count", "a"});
  str("CLAYDEM_GPU_PARTNERS", "cuda.partners", {"columns", "chunks"});
  str("CLAYDEM_GPU_WALLS", "cuda.walls", {"rows", "pose"});
  str("CLAYDEM_GPU_POSES", "cuda.poses", {"auto", "kernel", "rows"});
  str("CLAYDEM_GPU_SCATTER", "cuda.scatter", {"finish", "kernel"});
  if (auto v = value_of("CLAYDEM_GPU_PRUNE", {"1", "0"}))
    set("CLAYDEM_GPU_PRUNE", "cuda.prune", toml::value<bool>(*v == "1"), *v == "1" ? "true" : "false");
  if (auto v = value_of("CLAYDEM_GPU_OVERLAP", {"1", "0"}))
    set("CLAYDEM_GPU_OVERLAP", "cuda.overlap", toml::value<bool>(*v == "1"), *v == "1" ? "true" : "false");
  str("CLAYDEM_GPU_LAW", "law", {"auto", "general"});
  // The CPU variables act by being set, whatever their value.
  if (std::getenv("CLAYDEM_CPU_GENERAL_LAW")) set("CLAYDEM_CPU_GENERAL_LAW", "law", toml::value<std::string>("general"), "\"general\"");
  if (std::getenv("CLAYDEM_CPU_NO_PRUNE")) set("CLAYDEM_CPU_NO_PRUNE", "cpu.prune", toml::value<bool>(false), "false");
  if (std::getenv("CLAYDEM_CPU_NO_AVX2")) set("CLAYDEM_CPU_NO_AVX2", "cpu.simd", toml::value<std::string>("none"), "\"none\"");
  else if (std::getenv("CLAYDEM_CPU_NO_AVX512"))
    set("CLAYDEM_CPU_NO_AVX512", "cpu.simd", toml::value<std::string>("avx2"), "\"avx2\"");
}

// [backend]: the name, the law form, and per registered backend its modes (backend.<backend>.<key>).
void read_backend(const CaseReader& r, Case& c, const std::vector<std::string>& environment) {
  r.section("backend");
  BackendOptions& o = c.backend;
  o.name = r.string("backend.name", std::string("auto"), backend_names());
  o.law = r.string("backend.law", std::string("auto"), law_choices());
  o.modes.clear();
  for (const BackendEntry& e : backend_registry()) {
    const std::string sec = "backend." + e.name;
    r.section(sec);
    for (const BackendMode& m : e.modes) {
      const std::string key = sec + "." + m.key;
      const std::string v = m.boolean ? (r.boolean(key, m.allowed.front() == "true") ? "true" : "false")
                                      : r.string(key, m.allowed.front(), m.allowed);
      o.modes[e.name + "." + m.key] = v;
    }
  }
  // backend.environment: which environment variables set the values above (written by the reader; a case that
  // gives it keeps it as written, it sets nothing).
  if (r.has("backend.environment")) {
    r.accept("backend.environment");
    const toml::array* a = r.root().at_path("backend.environment").as_array();
    if (!a) r.fail("backend.environment", "must be an array of strings (it records environment overrides; it sets nothing)");
    for (const auto& e : *a)
      if (!e.is_string()) r.fail("backend.environment", "must be an array of strings (it records environment overrides; it sets nothing)");
  }
  c.backend_environment = environment;
  if (!environment.empty()) {
    toml::array a;
    for (const auto& n : environment) a.push_back(n);
    r.record("backend.environment", std::move(a));
  }
}

void read_scene(const CaseReader& r, Case& c) {
  r.section("scene");
  SceneConfig& s = c.scene;
  s.source = r.string("scene.source", std::string("random"), {"random", "stacks", "file", "explicit", "run"});
  s.platelets = static_cast<int>(r.integer("scene.platelets", 0, 0, 10000000));
  s.solid_fraction = r.number("scene.solid_fraction", 0.0, 0.0, 0.7, "(volume fraction)");
  s.min_separation = r.number("scene.min_separation", 0.004, 0.0, 1.0, "um");
  s.stack_gap = r.number("scene.stack_gap", 0.002, 1e-4, 0.1, "um");
  s.stack_height = static_cast<int>(r.integer("scene.stack_height", 0, 0, 100000));
  s.poses_file = r.string("scene.poses_file", std::string());
  if (s.source == "run" || r.has("scene.from")) {
    s.from = r.string("scene.from", std::string());
    s.from_point = r.string("scene.from_point", std::string("checkpoint"));
    if (s.source != "run") r.fail("scene.from", "is read only with scene.source = \"run\"");
    if (s.from.empty()) r.fail("scene.from", "missing; source = \"run\" needs a run directory, a restart point (.ckp) or a snapshot (.h5)");
    // `claydem run CASE --from RUN` replaces the scene of any case, also one that lists its platelets.
    if (s.source == "run") r.accept("scene.platelet");
  }
  if (s.source == "random" && s.platelets == 0 && s.solid_fraction == 0)
    r.fail("scene.platelets", "give scene.platelets (> 0) or scene.solid_fraction (> 0) for a random scene");
  if (s.source == "file" && s.poses_file.empty()) r.fail("scene.poses_file", "missing; source = \"file\" needs a poses CSV");
  if (s.source == "stacks" && (s.platelets == 0 || s.stack_height == 0))
    r.fail("scene.stack_height", "source = \"stacks\" needs scene.platelets and scene.stack_height > 0");
  if (s.source == "explicit") {
    r.accept("scene.platelet");
    const toml::node* n = r.root().at_path("scene.platelet").node();
    const toml::array* arr = n ? n->as_array() : nullptr;
    if (!arr || arr->empty()) r.fail("scene.platelet", "source = \"explicit\" needs [[scene.platelet]] entries");
    for (size_t i = 0; i < arr->size(); ++i) {
      const toml::table* t = (*arr)[i].as_table();
      const std::string where = r.file() + " [[scene.platelet]] #" + std::to_string(i + 1);
      if (!t) throw CaseError(where + ": must be a table");
      CaseReader er(*t, where);
      auto p = er.numbers("pos", 3, 3, -kBig, kBig, "um");
      Quat q{1, 0, 0, 0};
      if (er.has("quat")) {
        auto qv = er.numbers("quat", 4, 4, -1.0, 1.0, "");
        q = normalized(Quat{qv[0], qv[1], qv[2], qv[3]});
      }
      Vec3 v{0, 0, 0}, w{0, 0, 0};
      if (er.has("vel")) { auto vv = er.numbers("vel", 3, 3, -1e3, 1e3, "um/us"); v = {vv[0], vv[1], vv[2]}; }
      if (er.has("omega")) { auto vv = er.numbers("omega", 3, 3, -1e6, 1e6, "rad/us"); w = {vv[0], vv[1], vv[2]}; }
      er.reject_unknown();
      s.explicit_pos.push_back({p[0], p[1], p[2]});
      s.explicit_quat.push_back(q);
      s.explicit_vel.push_back(v);
      s.explicit_omega.push_back(w);
    }
  }
  // Container.
  r.section("scene.container");
  ContainerConfig& k = s.container;
  k.type = r.string("scene.container.type", std::string("none"), {"none", "cylinder", "box"});
  k.diameter = r.number("scene.container.diameter", 10.0, 0.1, 1e4, "um", true);
  k.height = r.number("scene.container.height", 20.0, 0.1, 1e4, "um", true);
  k.width = r.number("scene.container.width", 10.0, 0.1, 1e4, "um", true);
  k.top_platen = r.boolean("scene.container.top_platen", true);
  // Periodic box.
  r.section("scene.periodic");
  if (r.has("scene.periodic")) {
    s.periodic.enabled = true;
    auto lo = r.numbers("scene.periodic.lo", 3, 3, -kBig, kBig, "um");
    auto hi = r.numbers("scene.periodic.hi", 3, 3, -kBig, kBig, "um");
    s.periodic.lo = {lo[0], lo[1], lo[2]};
    s.periodic.hi = {hi[0], hi[1], hi[2]};
    if (r.has("scene.periodic.axes")) {
      r.accept("scene.periodic.axes");
      const toml::array* a = r.root().at_path("scene.periodic.axes").as_array();
      if (!a || a->size() != 3) r.fail("scene.periodic.axes", "must be an array of 3 booleans (x, y, z)");
      for (int i = 0; i < 3; ++i) {
        auto b = (*a)[i].value<bool>();
        if (!b) r.fail("scene.periodic.axes", "must be an array of 3 booleans (x, y, z)");
        s.periodic.axes[i] = *b;
      }
    }
    for (int i = 0; i < 3; ++i) {
      const double len = (&s.periodic.hi.x)[i] - (&s.periodic.lo.x)[i];
      if (!(len > 0)) r.fail("scene.periodic.hi", "must exceed scene.periodic.lo on every axis");
    }
    if (k.type != "none") r.fail("scene.container.type", "a periodic scene takes no container (set type = \"none\")");
  }
}

void read_stages(const CaseReader& r, Case& c, toml::array& resolved) {
  r.accept("stages");
  const toml::node* n = r.root().get("stages");
  if (!n) return;  // a case may declare no stages (calibration, analysis, benchmark)
  const toml::array* arr = n->as_array();
  if (!arr) r.fail("stages", "must be an array of tables ([[stages]])");
  for (size_t i = 0; i < arr->size(); ++i) {
    const toml::table* t = (*arr)[i].as_table();
    if (!t) throw CaseError(r.file() + " [[stages]] #" + std::to_string(i + 1) + ": must be a table");
    toml::table rs;
    c.stages.push_back(read_stage(*t, r.file(), i, &rs));  // host/stages/stage_config.cpp
    resolved.push_back(std::move(rs));
  }
  for (size_t i = 0; i < c.stages.size(); ++i)
    for (size_t j = 0; j < i; ++j)
      if (c.stages[i].name == c.stages[j].name)
        throw CaseError(r.file() + " [[stages]] #" + std::to_string(i + 1) + ": name \"" + c.stages[i].name +
                        "\" is used by stage #" + std::to_string(j + 1) + "; stage names must be unique");
}

// `base_dir`: where relative platelet.template_file and scene.poses_file paths are taken from (the case file's
// folder, as for include); empty: as written (relative to the working directory).
// `kept`: keys given with --set, which stay relative to the working directory (where the user typed them).
Case read_root(const toml::table& given, const std::string& file, const std::string& base_dir = "",
               const std::vector<std::string>& kept = {}) {
  // A speed preset fills in the speed keys the case leaves out, before anything is read or checked.
  toml::table root = given;
  apply_speed_preset(root, file);
  std::vector<std::string> environment;
  apply_backend_environment(root, file, environment);
  CaseReader r(root, file);
  Case c;
  c.file = file;
  r.section("run");
  c.name = r.string("run.name", std::string("case"));
  c.seed = static_cast<std::uint64_t>(r.integer("run.seed", 1, 0, (1LL << 62)));
  read_platelet(r, c);
  read_law(r, c);
  read_scene(r, c);
  r.section("physics");
  // g in um/us^2: 10 m/s^2 = 1e-5 um/us^2. A value near 10 is m/s^2 by mistake.
  c.gravity = r.number("physics.gravity", 1e-5, 0.0, 1e-2, "um/us^2 (10 m/s^2 is written 1e-5)");
  r.section("speed");
  c.speed.density_scale = r.number("speed.density_scale", 1.0, 1e-3, 1e9, "(mass multiplier)", true);
  c.speed.gravity_factor = r.number("speed.gravity_factor", 1.0, 0.0, 1e9, "(gravity multiplier)");
  c.speed.preset = r.string("speed.preset", std::string(), speed_preset_names());
  r.section("time");
  if (r.has("time.dt")) c.time.dt = r.number("time.dt", std::nullopt, 0.0, 10.0, "us", true);
  c.time.factor = r.number("time.factor", 0.2, 0.0, 2.0, "(fraction of the critical step)", true);
  c.time.contacts = r.number("time.contacts", 6.0, 1.0, 100.0, "(contacts per platelet)");
  r.section("neighbours");
  c.neighbours.skin = r.number("neighbours.skin", 0.005, 1e-5, 0.5, "um", true);
  toml::array resolved_stages;
  read_stages(r, c, resolved_stages);
  r.section("output");
  c.output.series_interval = r.number("output.series_interval", 10.0, 0.0, 1e12, "us", true);
  c.output.snapshot_interval = r.number("output.snapshot_interval", 0.0, 0.0, 1e12, "us");
  c.output.progress_seconds = r.number("output.progress_seconds", 5.0, 0.0, 1e6, "s");
  c.output.heartbeat_steps = r.integer("output.heartbeat_steps", 500, 0, 1000000000);
  c.output.hdf5 = r.boolean("output.hdf5", true);
  c.output.xdmf_spheres = r.boolean("output.xdmf_spheres", false);
  read_run_control_sections(r, c);  // [fidelity], [checkpoint]: host/stages/stage_config.cpp
  read_analysis_section(r, c.analysis);
  read_backend(r, c, environment);
  r.reject_unknown();
  if (c.scene.source == "random" && c.scene.container.type == "none" && !c.scene.periodic.enabled)
    r.fail("scene.container.type", "a random scene needs a container or a periodic box to fill");
  if (!base_dir.empty()) {
    auto resolve = [&](std::string& p, const char* key) {
      if (p.empty() || std::filesystem::path(p).is_absolute()) return;
      if (std::find(kept.begin(), kept.end(), key) != kept.end()) return;
      p = (std::filesystem::path(base_dir) / p).lexically_normal().string();
      r.record(key, toml::value<std::string>(p));
    };
    std::string* const files[kCaseFileKeys.size()] = {&c.template_file, &c.scene.poses_file, &c.scene.from};
    for (size_t i = 0; i < kCaseFileKeys.size(); ++i) resolve(*files[i], kCaseFileKeys[i]);
  }
  // The case as understood: every key with its resolved value, defaults included, so that a default that
  // changes between versions shows in a diff of two runs' case.resolved.toml.
  if (!resolved_stages.empty()) r.record("stages", std::move(resolved_stages));
  std::ostringstream os;
  os << r.resolved();
  c.resolved_toml = os.str();
  toml::table physics = r.resolved();
  physics.erase("backend");
  std::ostringstream ps;
  ps << physics;
  c.resolved_physics_toml = ps.str();
  return c;
}

toml::table parse_with_overrides(const std::string& text, const std::string& name,
                                 const std::vector<std::string>& overrides) {
  toml::table root;
  try {
    root = toml::parse(text, name);
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << name << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
    throw CaseError(os.str());
  }
  for (const auto& o : overrides) {
    const auto eq = o.find('=');
    if (eq == std::string::npos) throw CaseError("--set " + o + ": expected section.key=value");
    const std::string path = o.substr(0, eq), value = o.substr(eq + 1);
    toml::table parsed;
    try {
      parsed = toml::parse("v = " + value);
    } catch (const toml::parse_error&) {
      parsed = toml::parse("v = \"" + value + "\"");
    }
    toml::table* t = &root;
    size_t start = 0;
    for (size_t dot; (dot = path.find('.', start)) != std::string::npos; start = dot + 1) {
      const std::string part = path.substr(start, dot - start);
      if (!t->contains(part)) t->insert(part, toml::table{});
      // An array of tables is indexed by a number from 0: --set stages.1.max_time=50
      if (toml::array* arr = (*t)[part].as_array()) {
        start = dot + 1;
        dot = path.find('.', start);
        const std::string idx = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
        size_t k = 0;
        try { k = std::stoul(idx); } catch (const std::exception&) { k = arr->size(); }
        if (dot == std::string::npos || k >= arr->size() || !(*arr)[k].as_table())
          throw CaseError("--set " + o + ": " + part + " is an array of " + std::to_string(arr->size()) +
                          " tables; index it from 0, e.g. " + part + ".0.key=value");
        t = (*arr)[k].as_table();
        continue;
      }
      t = (*t)[part].as_table();
      if (!t) throw CaseError("--set " + o + ": " + part + " is not a table");
    }
    t->insert_or_assign(path.substr(start), *parsed.get("v"));
  }
  return root;
}

}  // namespace

Case read_case_string(const std::string& text, const std::string& name, const std::vector<std::string>& overrides) {
  return read_root(parse_with_overrides(text, name, overrides), name);
}
Case read_case_string(const std::string& text, const std::string& name) { return read_case_string(text, name, {}); }

namespace {

// Deep merge: keys of `over` win; tables merge recursively.
void merge_into(toml::table& base, const toml::table& over) {
  for (const auto& [k, v] : over) {
    if (const toml::table* ot = v.as_table()) {
      if (toml::table* bt = base[k].as_table()) {
        merge_into(*bt, *ot);
        continue;
      }
    }
    base.insert_or_assign(k, v);
  }
}

std::string slurp(const std::string& path, const std::string& what) {
  std::ifstream in(path);
  if (!in) throw CaseError(path + ": cannot open the " + what);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// `include = ["fragment.toml", ...]` at the top level: fragments (paths relative to the including file) are
// merged first, in order, and the including file's own keys win. Fragments may include further fragments.
toml::table load_with_includes(const std::string& path, int depth) {
  if (depth > 8) throw CaseError(path + ": include: nested more than 8 deep (a cycle?)");
  toml::table own = parse_with_overrides(slurp(path, depth ? "included case fragment" : "case file"), path, {});
  toml::table merged;
  if (const toml::node* inc = own.get("include")) {
    const toml::array* arr = inc->as_array();
    if (!arr) throw CaseError(path + ": include: must be an array of file names");
    const std::filesystem::path dir = std::filesystem::path(path).parent_path();
    for (const auto& e : *arr) {
      auto name = e.value<std::string>();
      if (!name) throw CaseError(path + ": include: entries must be strings (file names)");
      merge_into(merged, load_with_includes((dir / *name).string(), depth + 1));
    }
    own.erase("include");
  }
  merge_into(merged, own);
  return merged;
}

}  // namespace

Case read_case_file(const std::string& path, const std::vector<std::string>& overrides) {
  toml::table root = load_with_includes(path, 0);
  std::ostringstream os;
  os << root;
  // Overrides apply to the merged case. Relative file paths in the case are taken from the case file's folder;
  // one given with --set stays relative to the working directory (where the user typed it).
  std::vector<std::string> kept;
  for (const auto& o : overrides) kept.push_back(o.substr(0, o.find('=')));
  std::string base = std::filesystem::path(path).parent_path().string();
  if (base.empty()) base = ".";
  return read_root(parse_with_overrides(os.str(), path, overrides), path, base, kept);
}
Case read_case_file(const std::string& path) { return read_case_file(path, {}); }

void set_backend_name(Case& c, const std::string& name) {
  const auto names = backend_names();
  if (std::find(names.begin(), names.end(), name) == names.end()) {
    std::string list;
    for (const auto& n : names) list += (list.empty() ? "" : ", ") + n;
    throw CaseError(c.file + ": backend.name (or --backend) must be one of " + list + ", got '" + name + "'");
  }
  c.backend.name = name;
  toml::table t = toml::parse(c.resolved_toml);
  if (!t.contains("backend")) t.insert("backend", toml::table{});
  if (toml::table* b = t["backend"].as_table()) b->insert_or_assign("name", name);
  std::ostringstream os;
  os << t;
  c.resolved_toml = os.str();
}

LawTable make_law_table(const Case& c) {
  LawTable t;
  t.shape = c.law_shape;
  for (int k = 0; k < kNumLawClasses; ++k) t.cls[k] = make_coeffs(c.law[k], c.law_shape);
  return t;
}

PlateletTemplate make_template(const Case& c) {
  PlateletTemplate t;
  if (!c.template_file.empty() && std::filesystem::path(c.template_file).extension() == ".h5") {
    // claydem's own template.h5: every variant, in its body frame, with the mass and principal moments the
    // run had; kept exactly as written, so it and that run's poses read back are the same bodies.
    t = read_template_h5(c.template_file);
    if (!(t.mass > 0) || !(t.inertia.x > 0 && t.inertia.y > 0 && t.inertia.z > 0))
      throw CaseError(c.file + ": platelet.template_file: " + c.template_file + " holds no positive mass_pg and inertia");
    if (c.template_mass > 0) {
      t.inertia = (c.template_mass / t.mass) * t.inertia;
      t.mass = c.template_mass;
    }
  } else if (!c.template_file.empty()) {
    t = read_template_csv(c.template_file);
    const double mass = c.template_mass > 0 ? c.template_mass
                                            : c.platelet.density * hexagon_prism_volume(c.platelet.diameter, c.platelet.thickness);
    finalize_external_template(t, mass);
  } else {
    t = make_hexagonal_platelet(c.platelet);
  }
  if (c.speed.density_scale != 1.0) {
    t.mass *= c.speed.density_scale;
    t.inertia = c.speed.density_scale * t.inertia;
  }
  return t;
}

}  // namespace claydem
