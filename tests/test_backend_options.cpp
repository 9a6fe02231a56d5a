// Backend options as case keys ([backend], read once by the host from the registry): validated with messages
// naming the file, the key and the allowed values; environment overrides recorded in the resolved case; the
// modes reach the backend (its name() and its results); the registry's contents; the run's outputs say how the
// run was computed; the checkpoint's case hash ignores [backend] (a run may resume on another backend).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>

#include "case.hpp"
#include "case_reader.hpp"
#include "claydem/backend_registry.hpp"
#include "simulation.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

namespace {

// Two platelets 0.0028 um apart face to face (inside the cutoff), one short settle stage.
std::string two_platelet_case(const std::string& backend_section) {
  return std::string("[run]\nname = \"backend-options\"\n") + kSmallCaseLaw +
         "[scene]\nsource = \"explicit\"\n[[scene.platelet]]\npos = [0.0, 0.0, 0.0]\n[[scene.platelet]]\n"
         "pos = [0.01, 0.0, 0.0428]\n[time]\ndt = 1e-4\n[fidelity]\nbarriers = false\n"
         "[[stages]]\ntype = \"settle\"\nname = \"s\"\nmax_time = 0.001\ngravity = false\n"
         "[output]\nseries_interval = 0.0005\nprogress_seconds = 100.0\nhdf5 = false\n" +
         backend_section;
}

std::string message_of(const std::string& text) {
  try {
    read_case_string(text, "case.toml");
  } catch (const CaseError& e) {
    ::testing::Test::RecordProperty("message", e.what());
    return e.what();
  }
  return "(no error)";
}

// Sets an environment variable for the scope of one test.
struct EnvVar {
  std::string name;
  EnvVar(const std::string& n, const std::string& v) : name(n) { setenv(n.c_str(), v.c_str(), 1); }
  ~EnvVar() { unsetenv(name.c_str()); }
};

}  // namespace

TEST(BackendOptions, CaseKeysAreReadAndResolved) {
  const Case d = read_case_string(two_platelet_case(""), "case.toml");
  EXPECT_EQ(d.backend.name, "auto");
  EXPECT_EQ(d.backend.law, "auto");
  // Every registered backend's modes, defaults filled in from the registry.
  for (const BackendEntry& e : backend_registry())
    for (const BackendMode& m : e.modes) EXPECT_EQ(d.backend.mode(e.name, m.key, "?"), m.allowed.front()) << e.name << "." << m.key;
  EXPECT_THAT(d.resolved_toml, AllOf(HasSubstr("[backend]"), HasSubstr("name = 'auto'"), HasSubstr("[backend.cuda]"),
                                     HasSubstr("precision = 'double'"), HasSubstr("[backend.cpu]"), HasSubstr("simd = 'auto'")));

  const Case c = read_case_string(two_platelet_case("[backend]\nname = \"cpu\"\nlaw = \"general\"\n[backend.cpu]\n"
                                                    "simd = \"none\"\nprune = false\n[backend.cuda]\nreduction = \"atomic\"\n"),
                                  "case.toml");
  EXPECT_EQ(c.backend.name, "cpu");
  EXPECT_EQ(c.backend.law, "general");
  EXPECT_EQ(c.backend.mode("cpu", "simd", "?"), "none");
  EXPECT_EQ(c.backend.mode("cpu", "prune", "?"), "false");
  EXPECT_EQ(c.backend.mode("cuda", "reduction", "?"), "atomic");
  EXPECT_THAT(c.resolved_toml, AllOf(HasSubstr("law = 'general'"), HasSubstr("prune = false"), HasSubstr("reduction = 'atomic'")));
  // The resolved case reads back to itself.
  EXPECT_EQ(read_case_string(c.resolved_toml, "resolved.toml").resolved_toml, c.resolved_toml);
  // Backend keys are not part of the physics: the checkpoint's case hash covers the rest only.
  EXPECT_NE(c.resolved_toml, d.resolved_toml);
  EXPECT_EQ(c.resolved_physics_toml, d.resolved_physics_toml);
  EXPECT_THAT(c.resolved_physics_toml, Not(HasSubstr("[backend")));
}

TEST(BackendOptions, BadValuesNameFileKeyAndAllowedValues) {
  EXPECT_THAT(message_of(two_platelet_case("[backend]\nname = \"gpu\"\n")),
              AllOf(HasSubstr("case.toml"), HasSubstr("backend.name"), HasSubstr("\"gpu\""), HasSubstr("\"auto\", \"cpu\", \"cuda\"")));
  EXPECT_THAT(message_of(two_platelet_case("[backend]\nlaw = \"fast\"\n")),
              AllOf(HasSubstr("case.toml"), HasSubstr("backend.law"), HasSubstr("\"auto\", \"general\"")));
  EXPECT_THAT(message_of(two_platelet_case("[backend.cuda]\nprecision = \"half\"\n")),
              AllOf(HasSubstr("case.toml"), HasSubstr("backend.cuda.precision"), HasSubstr("\"double\", \"mixed\"")));
  EXPECT_THAT(message_of(two_platelet_case("[backend.cpu]\nsimd = \"avx512\"\n")),
              AllOf(HasSubstr("backend.cpu.simd"), HasSubstr("\"auto\", \"avx2\", \"none\"")));
  EXPECT_THAT(message_of(two_platelet_case("[backend.cpu]\nprune = \"yes\"\n")),
              AllOf(HasSubstr("backend.cpu.prune"), HasSubstr("true or false")));
  EXPECT_THAT(message_of(two_platelet_case("[backend.cuda]\nwalls = \"floor\"\n")),
              AllOf(HasSubstr("case.toml"), HasSubstr("backend.cuda.walls"), HasSubstr("\"rows\", \"pose\"")));
  EXPECT_THAT(message_of(two_platelet_case("[backend.cuda]\nprecison = \"mixed\"\n")),
              AllOf(HasSubstr("unknown key"), HasSubstr("backend.cuda.precison")));
  EXPECT_THAT(message_of(two_platelet_case("[backend.hip]\npath = \"rigid\"\n")),
              AllOf(HasSubstr("unknown key"), HasSubstr("backend.hip")));
  // --backend (RunOptions::backend) goes through the same list.
  Case c = read_case_string(two_platelet_case(""), "case.toml");
  try {
    set_backend_name(c, "opencl");
    ADD_FAILURE() << "no error";
  } catch (const CaseError& e) {
    EXPECT_THAT(std::string(e.what()), AllOf(HasSubstr("backend.name"), HasSubstr("auto, cpu, cuda"), HasSubstr("opencl")));
  }
}

TEST(BackendOptions, EnvironmentOverridesAreRecordedInTheResolvedCase) {
  Case c;
  {
    EnvVar path("CLAYDEM_GPU_PATH", "rigid"), simd("CLAYDEM_CPU_NO_AVX512", "1"), law("CLAYDEM_CPU_GENERAL_LAW", "1");
    c = read_case_string(two_platelet_case("[backend.cuda]\npath = \"sphere\"\n"), "case.toml");
  }
  EXPECT_EQ(c.backend.mode("cuda", "path", "?"), "rigid");  // the environment wins over the file ...
  EXPECT_EQ(c.backend.mode("cpu", "simd", "?"), "avx2");
  EXPECT_EQ(c.backend.law, "general");
  ASSERT_EQ(c.backend_environment.size(), 3u);
  // ... and the resolved case says so: the values that ran and which variables set them.
  EXPECT_THAT(c.resolved_toml, AllOf(HasSubstr("path = 'rigid'"), HasSubstr("simd = 'avx2'"), HasSubstr("environment = ["),
                                     HasSubstr("CLAYDEM_GPU_PATH=rigid -> backend.cuda.path"),
                                     HasSubstr("CLAYDEM_CPU_NO_AVX512=1 -> backend.cpu.simd")));
  // Read back without the variables it is the same case.
  EXPECT_EQ(read_case_string(c.resolved_toml, "resolved.toml").resolved_toml, c.resolved_toml);
  // Without them nothing is overridden or listed.
  const Case plain = read_case_string(two_platelet_case(""), "case.toml");
  EXPECT_TRUE(plain.backend_environment.empty());
  EXPECT_THAT(plain.resolved_toml, Not(HasSubstr("environment")));
  // A bad value names the variable and the allowed values.
  EnvVar bad("CLAYDEM_GPU_PRUNE", "off");
  EXPECT_THAT(message_of(two_platelet_case("")), AllOf(HasSubstr("CLAYDEM_GPU_PRUNE"), HasSubstr("1, 0"), HasSubstr("'off'")));
}

namespace {
// A [backend.cuda] key with its environment variable: the variable overrides the case's value and is recorded; a
// bad value in either names the variable or the key and the allowed values.
struct KeyWithOverride {
  const char* var;
  const char* key;
  const char* case_value;   // what the case gives
  const char* env_value;    // what the variable overrides it with
  const char* bad_env;      // not allowed, through the variable
  const char* bad_case;     // not allowed, in the case
  const char* listed;       // the allowed values as the variable's message lists them
  const char* quoted;       // and as the key's message quotes them
};
void expect_key_with_override(const KeyWithOverride& k) {
  const std::string key = k.key;
  {
    EnvVar v(k.var, k.env_value);
    const Case c =
        read_case_string(two_platelet_case("[backend.cuda]\n" + key + " = \"" + k.case_value + "\"\n"), "case.toml");
    EXPECT_EQ(c.backend.mode("cuda", key, "?"), k.env_value);
    EXPECT_THAT(c.resolved_toml, HasSubstr(std::string(k.var) + "=" + k.env_value + " -> backend.cuda." + key));
  }
  {
    EnvVar bad(k.var, k.bad_env);
    EXPECT_THAT(message_of(two_platelet_case("")),
                AllOf(HasSubstr(k.var), HasSubstr(k.listed), HasSubstr(std::string("'") + k.bad_env + "'")));
  }
  EXPECT_THAT(message_of(two_platelet_case("[backend.cuda]\n" + key + " = \"" + k.bad_case + "\"\n")),
              AllOf(HasSubstr("case.toml"), HasSubstr("backend.cuda." + key), HasSubstr(k.quoted), HasSubstr(k.bad_case)));
}
}  // namespace

// backend.cuda.scatter (the fused step's pair sums gathered by the finish, or a scatter kernel).
TEST(BackendOptions, ScatterFormIsACaseKeyAndAnOverride) {
  expect_key_with_override({"CLAYDEM_GPU_SCATTER", "scatter", "finish", "kernel", "gather", "atomic", "finish, kernel",
                            "\"finish\", \"kernel\""});
}

// backend.cuda.pair_skin (the platelet-pair list's skin as a multiple of the rows').
TEST(BackendOptions, PairSkinIsACaseKeyAndAnOverride) {
  expect_key_with_override({"CLAYDEM_GPU_PAIR_SKIN", "pair_skin", "4", "1", "3", "16", "1, 2, 4, 8",
                            "\"1\", \"2\", \"4\", \"8\""});
}

// backend.cuda.narrow (the rebuild's fill from the count pass's stashed rows, or a second search).
TEST(BackendOptions, NarrowFillIsACaseKeyAndAnOverride) {
  expect_key_with_override({"CLAYDEM_GPU_NARROW", "narrow", "search", "stash", "twice", "kept", "stash, search",
                            "\"stash\", \"search\""});
}

TEST(BackendOptions, RegistryListsBackendsAndWhatTheySupport) {
  EXPECT_EQ(backend_names(), (std::vector<std::string>{"auto", "cpu", "cuda"}));
  const BackendEntry* cpu = find_backend("cpu");
  ASSERT_NE(cpu, nullptr);
  EXPECT_TRUE(cpu->built);
  EXPECT_TRUE(cpu->available());
  EXPECT_EQ(cpu->allowed("simd"), (std::vector<std::string>{"auto", "avx2", "none"}));
  const BackendEntry* cuda = find_backend("cuda");
  ASSERT_NE(cuda, nullptr);
  EXPECT_EQ(cuda->allowed("precision"), (std::vector<std::string>{"double", "mixed"}));
  EXPECT_EQ(cuda->allowed("reduction"), (std::vector<std::string>{"fixed", "atomic"}));
  EXPECT_EQ(cuda->allowed("walls"), (std::vector<std::string>{"rows", "pose"}));
  EXPECT_EQ(cuda->allowed("poses"), (std::vector<std::string>{"auto", "kernel", "rows"}));
  EXPECT_EQ(cuda->allowed("scatter"), (std::vector<std::string>{"finish", "kernel"}));
  EXPECT_EQ(cuda->allowed("pair_skin"), (std::vector<std::string>{"1", "2", "4", "8"}));
  EXPECT_EQ(cuda->allowed("narrow"), (std::vector<std::string>{"stash", "search"}));
  EXPECT_TRUE(cuda->allowed("simd").empty());
  EXPECT_EQ(find_backend("opencl"), nullptr);
  BackendOptions o;
  o.name = "cuda";
  if (!cuda->built) {
    try {
      make_backend(o);
      ADD_FAILURE() << "no error";
    } catch (const std::runtime_error& e) {
      EXPECT_THAT(std::string(e.what()), AllOf(HasSubstr("backend.name = cuda"), HasSubstr("built without")));
    }
  }
  // A mode value the backend does not support is refused by name, before anything is built.
  o.name = "cpu";
  o.modes["cpu.simd"] = "sse";
  try {
    make_backend(o);
    ADD_FAILURE() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_THAT(std::string(e.what()), AllOf(HasSubstr("backend.cpu.simd"), HasSubstr("auto, avx2, none"), HasSubstr("sse")));
  }
  // auto is the CPU where no GPU backend is available.
  o = BackendOptions{};
  EXPECT_EQ(resolve_backend_name(o), cuda->built && cuda->available() ? "cuda" : "cpu");
}

// The CPU modes reach the backend: its name says which kernel, list and law ran, and the plain kernel with the
// general law and no pruning gives the default's forces to round-off (a different code path for each).
TEST(BackendOptions, CpuModesReachTheBackend) {
  const PlateletTemplate& t = default_template();
  const LawTable law = test_law();
  PlateletState s;
  const Quat qb = quat_from_axis_angle({0, 0, 1}, 0.3);
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add(place_at_separation(t, {0, 0, 0}, {1, 0, 0, 0}, qb, {0.04, -0.02, 1.0}, 0.0021), qb);
  BackendOptions def;
  def.name = "cpu";
  BackendOptions plain = def;
  plain.law = "general";
  plain.modes = {{"cpu.simd", "none"}, {"cpu.prune", "false"}};
  auto a = make_backend(def), b = make_backend(plain);
  a->initialize(make_setup(t, law, Box{}, {}, 1), s);
  b->initialize(make_setup(t, law, Box{}, {}, 1), s);
  EXPECT_THAT(a->name(), AllOf(HasSubstr("cpu ("), HasSubstr(", prune, law fixed65+logistic)")));
  EXPECT_EQ(b->name(), "cpu (none, no prune, law general)");
  PlateletState sa, sb;
  a->download(sa);
  b->download(sb);
  ASSERT_GT(norm(sa.force[0]), 0.1);
  EXPECT_LE(norm(sa.force[0] - sb.force[0]), 1e-12 * norm(sa.force[0]));
  EXPECT_LE(norm(sa.torque[0] - sb.torque[0]), 1e-12 * norm(sa.torque[0]) + 1e-15);
  EXPECT_EQ(a->report().interacting_pairs, b->report().interacting_pairs);
}

// A run writes its backend and modes: case.resolved.toml holds [backend] as resolved (with --backend applied)
// and its header, like series.csv's, names the backend with the modes that ran.
TEST(BackendOptions, RunOutputsSayHowTheRunWasComputed) {
  TempDir dir("backend_outputs");
  Case c = read_case_string(two_platelet_case("[backend.cpu]\nsimd = \"none\"\n"), "case.toml");
  RunOptions o;
  o.out_dir = dir.file("run");
  o.threads = 1;
  o.quiet = true;
  o.backend = "cpu";  // as --backend cpu
  Simulation sim(std::move(c), o);
  sim.open_output();
  const std::string resolved = read_text(dir.file("run/case.resolved.toml"));
  EXPECT_THAT(resolved, AllOf(HasSubstr("backend cpu (none, prune, law fixed65)"), HasSubstr("name = 'cpu'"),
                              HasSubstr("simd = 'none'")));
  EXPECT_THAT(read_text(dir.file("run/series.csv")), HasSubstr("backend cpu (none, prune, law fixed65)"));
  EXPECT_EQ(sim.config().backend.name, "cpu");
}
