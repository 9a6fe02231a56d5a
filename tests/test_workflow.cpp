// The user's workflow: a run says what produced it (--version with the build's commit, run.log, provenance in
// every output's header, every default in case.resolved.toml).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <sstream>

#include <nlohmann/json.hpp>
#include <toml++/toml.h>

#include "analysis/analysis.hpp"
#include "analysis/analysis_io.hpp"
#include "build_info.hpp"
#include "case.hpp"
#include "case_reader.hpp"
#include "simulation.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;
using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::StartsWith;

namespace {

struct Cli {
  int exit_code = -1;
  std::string output;
};

Cli claydem_cli(const std::string& args, const TempDir& dir) {
  const std::string log = dir.file("cli_out.txt");
  const std::string cmd = std::string("'") + CLAYDEM_BINARY + "' " + args + " > '" + log + "' 2>&1";
  const int status = std::system(cmd.c_str());
  Cli r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.output = read_text(log);
  return r;
}

// Two platelets in free space, 20 steps.
const std::string kTwoPlatelets = R"([run]
name = "two"
)" + std::string(kSmallCaseLaw) + R"(
[scene]
source = "explicit"
[[scene.platelet]]
pos = [0.0, 0.0, 0.0]
[[scene.platelet]]
pos = [0.0, 0.0, 0.046]
vel = [0.0, 0.0, -0.01]
[time]
dt = 1e-4
[[stages]]
type = "settle"
name = "short"
max_time = 0.002
gravity = false
[output]
series_interval = 0.001
[fidelity]
barriers = false
)";

std::string first_line(const std::string& text) { return text.substr(0, text.find('\n')); }

}  // namespace

TEST(Workflow, ResolvedCaseHoldsEveryDefault) {
  const Case c = read_case_string(kTwoPlatelets, "two.toml");
  const toml::table t = toml::parse(c.resolved_toml);
  // Keys the file does not mention, with the defaults the reader applied.
  EXPECT_EQ(t.at_path("neighbours.skin").value<double>(), 0.005);
  EXPECT_EQ(t.at_path("output.progress_seconds").value<double>(), c.output.progress_seconds);
  EXPECT_EQ(t.at_path("platelet.variants").value<int64_t>(), 16);
  EXPECT_EQ(t.at_path("checkpoint.exact_resume").value<bool>(), true);
  EXPECT_EQ(t.at_path("scene.container.type").value<std::string>(), "none");
  EXPECT_EQ(t.at_path("law.FF.B").value<double>(), 0.0);
  EXPECT_EQ(t.at_path("analysis.ff_separation").value<std::string>(), "paper");
  // A stage's defaults, its name and type.
  EXPECT_EQ(t.at_path("stages[0].window").value<int64_t>(), 3);
  EXPECT_EQ(t.at_path("stages[0].ke_per_platelet").value<double>(), 1e-9);
  EXPECT_EQ(t.at_path("stages[0].name").value<std::string>(), "short");
  EXPECT_EQ(t.at_path("stages[0].scale_factor").value<double>(), 0.99);
  // Keys given in the file keep their values; the explicit platelets are kept as written.
  EXPECT_EQ(t.at_path("time.dt").value<double>(), 1e-4);
  EXPECT_EQ(t.at_path("scene.platelet[1].vel[2]").value<double>(), -0.01);
  // An optional key without a default that the file omits stays absent (no value to write).
  EXPECT_FALSE(read_case_string("[scene]\nsource = \"explicit\"\n[[scene.platelet]]\npos = [0.0, 0.0, 0.0]\n" +
                                    std::string(kSmallCaseLaw), "x.toml")
                   .resolved_toml.find("dt =") != std::string::npos);
  // The resolved case reads back as the same case: reading it again resolves to the identical text.
  const Case again = read_case_string(c.resolved_toml, "resolved.toml");
  EXPECT_EQ(again.resolved_toml, c.resolved_toml);
  // A compress stage given by a series records the ratio default; the series and the explicit list do not mix.
  const Case k = read_case_string(R"([scene]
source = "random"
platelets = 4
[scene.container]
type = "cylinder"
[[stages]]
type = "compress"
max_time = 1.0
sigma_start = 1.0
sigma_end = 4.0
)" + std::string(kSmallCaseLaw), "k.toml");
  const toml::table kt = toml::parse(k.resolved_toml);
  EXPECT_EQ(kt.at_path("stages[0].ratio").value<double>(), 2.0);
  EXPECT_EQ(kt.at_path("stages[0].servo.interval").value<int64_t>(), 20);
  EXPECT_FALSE(kt.at_path("stages[0].targets"));
  EXPECT_EQ(read_case_string(k.resolved_toml, "k2.toml").resolved_toml, k.resolved_toml);
}

TEST(Workflow, VersionNamesTheBuildCommit) {
  TempDir dir("wf_version");
  const Cli r = claydem_cli("--version", dir);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  const BuildInfo& b = build_info();
  EXPECT_FALSE(std::string(b.commit).empty());
  EXPECT_THAT(r.output, AllOf(HasSubstr(std::string("claydem ") + b.version), HasSubstr(std::string("commit ") + b.commit),
                              HasSubstr(b.build_type), HasSubstr(b.cuda ? "CUDA on" : "CUDA off")));
}

TEST(Workflow, RunLogAndHeadersSayWhatRan) {
  TempDir dir("wf_run");
  const std::string out = dir.file("run");
  write_text(dir.file("two.toml"), kTwoPlatelets);
  const Cli r = claydem_cli("run '" + dir.file("two.toml") + "' --out '" + out + "' --threads 1 --backend cpu", dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  // The backend with the modes that ran (kernels/cpu: SIMD width, pruning, law form), the GPU, the threads.
  const std::string provenance = "); GPU none; threads 1";
  EXPECT_THAT(r.output, HasSubstr("backend cpu ("));
  EXPECT_THAT(r.output, AllOf(HasSubstr(build_summary()), HasSubstr(provenance)));
  // run.log holds every line the run printed, each with a time stamp and a level.
  ASSERT_TRUE(std::filesystem::exists(out + "/run.log"));
  const std::string log = read_text(out + "/run.log");
  std::istringstream printed(r.output);
  int lines = 0;
  for (std::string line; std::getline(printed, line);) {
    if (line.empty()) continue;
    EXPECT_THAT(log, HasSubstr("] " + line)) << "not in run.log: " << line;
    ++lines;
  }
  EXPECT_GT(lines, 5);
  EXPECT_THAT(log, AllOf(HasSubstr("[info] claydem: build and backend: " + build_summary()), HasSubstr(provenance)));
  // Every output's header names the build, the backend, the GPU and the threads.
  const std::string series = read_text(out + "/series.csv");
  EXPECT_THAT(first_line(series), AllOf(StartsWith("# produced by: " + build_summary()), HasSubstr(provenance)));
  EXPECT_THAT(series.substr(series.find('\n') + 1), StartsWith("step,time_us,"));
  EXPECT_THAT(first_line(read_text(out + "/stages.csv")), AllOf(StartsWith("# produced by: "), HasSubstr(provenance)));
  EXPECT_THAT(read_text(out + "/fidelity.txt"),
              AllOf(HasSubstr("produced by: " + build_summary() + "; backend cpu ("), HasSubstr(provenance)));
  const std::string resolved = read_text(out + "/case.resolved.toml");
  EXPECT_THAT(resolved, AllOf(HasSubstr("# produced by: " + build_summary()), HasSubstr(provenance),
                              HasSubstr("progress_seconds = ")));
}

TEST(Workflow, RefusedSecondRunLeavesTheFirstRunsLogAlone) {
  // A second run into the same directory fails; the failure reaches the screen, and the first run's log keeps
  // only that run (the second never owned the directory).
  TempDir dir("wf_err");
  const std::string out = dir.file("run");
  write_text(dir.file("two.toml"), kTwoPlatelets);
  ASSERT_EQ(claydem_cli("run '" + dir.file("two.toml") + "' --out '" + out + "' --threads 1 --backend cpu", dir).exit_code, 0);
  const std::string before = read_text(out + "/run.log");
  const Cli again = claydem_cli("run '" + dir.file("two.toml") + "' --out '" + out + "' --threads 1 --backend cpu", dir);
  EXPECT_NE(again.exit_code, 0);
  EXPECT_THAT(again.output, HasSubstr("claydem: error:"));
  EXPECT_EQ(read_text(out + "/run.log"), before);
}

namespace claydem::test {
std::string experiment_stack_case(const std::string& stages, const std::string& extra);
Case experiment_case_from_text(const std::string& text, const std::string& name);
extern const char* kStackStages;
}  // namespace claydem::test

namespace {

// Runs the three-platelet stack (settle, load 10 -> 20 kPa, unload 5 kPa) and returns what it printed and
// the final state.
std::string run_stack(const std::string& output_keys, PlateletState& final_state, bool quiet) {
  std::string text = experiment_stack_case(kStackStages, "");
  const std::string from = "progress_seconds = 1000\n";
  text.replace(text.find(from), from.size(), output_keys);
  Case c = experiment_case_from_text(text, "progress.toml");
  RunOptions o;
  o.backend = "cpu";
  o.quiet = quiet;
  o.write_outputs = false;
  o.threads = 1;
  std::ostringstream captured;
  std::streambuf* saved = std::cout.rdbuf(captured.rdbuf());
  Simulation sim(std::move(c), o);
  sim.run();
  std::cout.rdbuf(saved);
  EXPECT_TRUE(sim.finished());
  sim.backend().download(final_state);
  return captured.str();
}

std::vector<std::string> lines_with(const std::string& text, const std::string& needle) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string l; std::getline(in, l);)
    if (l.find(needle) != std::string::npos) out.push_back(l);
  return out;
}

}  // namespace

TEST(Workflow, ProgressLinesShowTheCriterionAgainstItsThresholds) {
  PlateletState with_heartbeat, without;
  const std::string out = run_stack("progress_seconds = 0\nheartbeat_steps = 7\n", with_heartbeat, false);
  // Settling: KE per platelet against ke_per_platelet, largest speed against max_speed, calm checks of the window.
  const auto settle = lines_with(out, "[rest] step");
  ASSERT_FALSE(settle.empty()) << out;
  const auto settle_checks = lines_with(out, "| KE/platelet");
  ASSERT_FALSE(settle_checks.empty()) << out;
  EXPECT_THAT(settle_checks.front(), AllOf(HasSubstr("(< 1.0e-06)"), HasSubstr("(< 5.0e-03)"), HasSubstr("/2 |"),
                                           HasSubstr("us/h")));
  // Loading: sigma against target +- tolerance * target, unbalanced against its bound, checks in the band.
  const auto load = lines_with(out, "(target 10 +- 0.5)");
  ASSERT_FALSE(load.empty()) << out;
  EXPECT_THAT(load.back(), AllOf(HasSubstr("[load]"), HasSubstr("target 1/2"), HasSubstr("(< 0.05)"), HasSubstr("in band "),
                                 HasSubstr("/3 |")));
  // A real ETA once a target of the stage is done (the second target), never the stage's time cap.
  EXPECT_FALSE(lines_with(out, "(target 20 +- 1)").empty());
  for (const auto& l : lines_with(out, "(target 20 +- 1)")) EXPECT_THAT(l, HasSubstr("(1 targets done)")) << l;
  for (const auto& l : lines_with(out, "(target 10 +- 0.5)")) EXPECT_THAT(l, HasSubstr("ETA unknown")) << l;
  EXPECT_TRUE(lines_with(out, "ETA <=").empty());
  // Heartbeats between checks (chunks of 7 steps, checks every 400 steps while settling).
  EXPECT_FALSE(lines_with(out, "between checks").empty()) << out;
  // The stage loops' clock counts every step of the stage table (settle, both targets, unload) and a positive rate.
  long long table_steps = 0;
  {
    std::istringstream in(out.substr(out.find("claydem: stage times")));
    std::string l;
    std::getline(in, l);
    while (std::getline(in, l) && l.rfind("  ", 0) == 0) {
      std::istringstream row(l);
      std::string name;
      long long n = 0;
      row >> name >> n;
      table_steps += n;
    }
  }
  const auto clock = lines_with(out, "claydem: the stage loops (this process): ");
  ASSERT_EQ(clock.size(), 1u) << out;
  const std::string tail = clock[0].substr(clock[0].find("): ") + 3);
  EXPECT_GT(table_steps, 1000);
  EXPECT_EQ(std::stoll(tail), table_steps) << clock[0];
  EXPECT_GT(std::stod(tail.substr(tail.find(" = ") + 3)), 0.0) << clock[0];
  // The heartbeat's chunks do not change the trajectory: bitwise the same final state without them.
  const std::string quiet = run_stack("progress_seconds = 1000\nheartbeat_steps = 0\n", without, true);
  EXPECT_TRUE(quiet.empty());
  ASSERT_EQ(with_heartbeat.count(), without.count());
  for (int i = 0; i < without.count(); ++i) {
    EXPECT_EQ(with_heartbeat.pos[i].x, without.pos[i].x);
    EXPECT_EQ(with_heartbeat.pos[i].z, without.pos[i].z);
    EXPECT_EQ(with_heartbeat.vel[i].z, without.vel[i].z);
  }
}

TEST(Workflow, DataFilesResolveAgainstTheCaseFilesFolder) {
  TempDir dir("wf_paths");
  std::filesystem::create_directories(dir.file("cases/data"));
  write_text(dir.file("cases/data/p.csv"), "id,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n1,0,0,0.046,1,0,0,0\n");
  const std::string text = "[scene]\nsource = \"file\"\nposes_file = \"data/p.csv\"\n" + std::string(kSmallCaseLaw);
  write_text(dir.file("cases/c.toml"), text);
  const Case c = read_case_file(dir.file("cases/c.toml"));
  EXPECT_EQ(std::filesystem::path(c.scene.poses_file), std::filesystem::path(dir.file("cases/data/p.csv")).lexically_normal());
  EXPECT_THAT(c.resolved_toml, HasSubstr(dir.file("cases/data/p.csv")));
  // An absolute path is kept; a path given with --set stays relative to the working directory.
  EXPECT_EQ(read_case_file(dir.file("cases/c.toml"), {"scene.poses_file=\"" + dir.file("x.csv") + "\""}).scene.poses_file,
            dir.file("x.csv"));
  EXPECT_EQ(read_case_file(dir.file("cases/c.toml"), {"scene.poses_file=rel/p.csv"}).scene.poses_file, "rel/p.csv");
}

TEST(Workflow, StageNamesMustBeSafeInFilesCsvAndJson) {
  const std::string base = "[scene]\nsource = \"explicit\"\n[[scene.platelet]]\npos = [0.0, 0.0, 0.0]\n" +
                           std::string(kSmallCaseLaw) + "[[stages]]\ntype = \"settle\"\nmax_time = 1.0\nname = ";
  for (const char* bad : {"\"a,b\"", "\"x/y\"", "\"with space\"", "\"q\\\"uote\"", "\"\"", "\".hidden\""}) {
    try {
      read_case_string(base + bad + "\n", "names.toml");
      ADD_FAILURE() << bad << " accepted";
    } catch (const CaseError& e) {
      EXPECT_THAT(e.what(), AllOf(HasSubstr("names.toml"), HasSubstr("[[stages]] #1"), HasSubstr("name"),
                                  HasSubstr("letters, digits")))
          << bad;
    }
  }
  EXPECT_EQ(read_case_string(base + "\"load-2_b.1\"\n", "names.toml").stages[0].name, "load-2_b.1");
}

TEST(Workflow, AnalysisJsonIsValidWhateverTheStageName) {
  // A snapshot from elsewhere may carry any stage text; the JSON stays valid and holds it exactly.
  PlateletState s;
  s.add({0, 0, 0}, {1, 0, 0, 0});
  s.add({5, 0, 0}, {1, 0, 0, 0});
  const AnalysisOptions o;
  const AnalysisResult r = analyze(default_template(), o, s, {}, Box{});
  Snapshot snap;
  snap.state = s;
  snap.time = 1.5;
  snap.stage = "load \"a\", b\\c\n";
  TempDir dir("wf_json");
  WriteOptions w;
  w.spheres = false;
  write_analysis_files(dir.file("a"), "s", snap, default_template(), o, r, w);
  const nlohmann::json j = nlohmann::json::parse(read_text(dir.file("a/s.json")));
  EXPECT_EQ(j.at("stage").get<std::string>(), snap.stage);
  EXPECT_EQ(j.at("time_us").get<double>(), 1.5);
  EXPECT_EQ(j.at("platelets").get<int>(), 2);
  EXPECT_TRUE(j.at("fractal_fit").at("D").is_null());  // no fit: null, never 0
}
