// Branching from a settled sample (scene.source = "run", host/branch.hpp) and resuming with changed later
// stages (resume_conflicts, host/checkpoint.hpp), on the three-platelet stack of test_experiment.cpp (CPU,
// two threads, seconds):
//   settle once; load the settled sample through two programmes, each from the settle end's restart point;
//   each branch ends bitwise where the straight run of the same stages ends (state, walls, clock, stage
//   results, series rows); every stage and target end keeps its restart point; a resume may change the
//   stages not yet started but not one that ran (refused, naming the key, nothing written).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "branch.hpp"
#include "case.hpp"
#include "checkpoint.hpp"
#include "simulation.hpp"
#include "test_helpers.hpp"

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::Not;

namespace claydem::test {

Case experiment_case_from_text(const std::string& text, const std::string& name);  // test_experiment.cpp

namespace {

const char* kRest = R"(
[[stages]]
type = "settle"
name = "rest"
max_time = 2.0
check_interval = 0.02
scale_factor = 0.5
scale_interval = 0.01
ke_per_platelet = 1e-6
max_speed = 5e-3
window = 2
)";

std::string compress_stage(const std::string& name, const std::string& targets, double approach_gap) {
  std::ostringstream o;
  o << "\n[[stages]]\ntype = \"compress\"\nname = \"" << name << "\"\ntargets = " << targets
    << "\nmax_time = 3.0\ncheck_interval = 0.01\nlocal_damping = 0.2\ntolerance = 0.05\nunbalanced = 0.05\n"
    << "consecutive = 3\napproach_gap = " << approach_gap << "\nservo = { alpha = 0.5, speed_fraction = 0.1, interval = 20 }\n";
  return o.str();
}

// Programme A: load to 10 and 20 kPa, unload to 5 kPa. Programme B: one load to 15 kPa.
std::string programme_a() { return compress_stage("load", "[10.0, 20.0]", 0.01) + compress_stage("unload", "[5.0]", 0.0); }
std::string programme_b() { return compress_stage("load", "[15.0]", 0.01); }

// The stack of test_experiment.cpp (three platelets, a cylinder, no gravity); `scene` replaces its platelets.
std::string stack_case(const std::string& scene, const std::string& stages) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"stack\"\n"
    << "[scene]\n";
  if (scene.empty()) {
    o << "source = \"explicit\"\n";
    const double t = 0.04, s = 0.002;
    const double twist[3] = {0.0, 0.61, 1.37};
    for (int k = 0; k < 3; ++k) {
      const double z = 0.5 * t + s + k * (t + s);
      const double a = 0.5 * twist[k];
      o << "[[scene.platelet]]\npos = [" << 0.001 * k << ", 0.0, " << z << "]\nquat = [" << std::cos(a) << ", 0.0, 0.0, "
        << std::sin(a) << "]\nvel = [0.0, 0.0, " << (k == 2 ? -0.003 : 0.0) << "]\n";
    }
  } else {
    o << scene << "\n";
  }
  o << "[scene.container]\ntype = \"cylinder\"\ndiameter = 1.3\nheight = 0.3\n"
    << "[speed]\ngravity_factor = 0.0\n"
    << "[time]\ndt = 5e-5\n"
    << "[checkpoint]\ninterval_seconds = 0\n"
    << "[fidelity]\nbarriers = false\n"
    << "[output]\nseries_interval = 0.05\nprogress_seconds = 1000\nhdf5 = false\n"
    << stages;
  return o.str();
}

std::string from_run(const std::string& dir, const std::string& point) {
  return "source = \"run\"\nfrom = \"" + dir + "\"\nfrom_point = \"" + point + "\"";
}

RunOptions options(const std::string& dir) {
  RunOptions o;
  o.backend = "cpu";
  o.quiet = true;
  o.threads = 2;
  o.out_dir = dir;
  return o;
}

std::unique_ptr<Simulation> run_case(const std::string& text, const std::string& dir, const std::string& resume = "") {
  RunOptions o = options(resume.empty() ? dir : "");
  o.resume_dir = resume;
  auto s = std::make_unique<Simulation>(experiment_case_from_text(text, "branch.toml"), o);
  s->open_output();
  s->run();
  return s;
}

template <class T>
bool same_bytes(const std::vector<T>& a, const std::vector<T>& b) {
  return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

void expect_same_end(Simulation& a, Simulation& b) {
  PlateletState sa, sb;
  a.backend().download(sa);
  b.backend().download(sb);
  ASSERT_EQ(sa.count(), sb.count());
  EXPECT_TRUE(same_bytes(sa.id, sb.id)) << "ids differ";
  EXPECT_TRUE(same_bytes(sa.pos, sb.pos)) << "positions differ";
  EXPECT_TRUE(same_bytes(sa.quat, sb.quat)) << "orientations differ";
  EXPECT_TRUE(same_bytes(sa.vel, sb.vel)) << "velocities differ";
  EXPECT_TRUE(same_bytes(sa.angmom, sb.angmom)) << "angular momenta differ";
  EXPECT_TRUE(same_bytes(sa.force, sb.force)) << "forces differ";
  const auto wa = a.backend().walls(), wb = b.backend().walls();
  ASSERT_EQ(wa.size(), wb.size());
  for (size_t i = 0; i < wa.size(); ++i) {
    EXPECT_EQ(std::memcmp(&wa[i].point, &wb[i].point, sizeof(Vec3)), 0) << wa[i].name;
    EXPECT_EQ(std::memcmp(&wa[i].speed, &wb[i].speed, sizeof(double)), 0) << wa[i].name;
  }
  EXPECT_EQ(a.step(), b.step());
  EXPECT_EQ(std::memcmp(&a.progress().time, &b.progress().time, sizeof(double)), 0) << "clocks differ";
}

// The stage results of `branch` equal the last ones of `straight` (same names, steps, stresses, void ratios).
void expect_same_results(const Simulation& straight, const Simulation& branch, size_t skipped) {
  ASSERT_EQ(straight.results().size(), branch.results().size() + skipped);
  for (size_t i = 0; i < branch.results().size(); ++i) {
    const auto &x = straight.results()[i + skipped], &y = branch.results()[i];
    EXPECT_EQ(x.name, y.name);
    EXPECT_EQ(x.criterion_met, y.criterion_met) << x.name;
    EXPECT_EQ(x.steps, y.steps) << x.name;
    EXPECT_EQ(std::memcmp(&x.sigma_top, &y.sigma_top, sizeof(double)), 0) << x.name;
    EXPECT_EQ(std::memcmp(&x.void_ratio, &y.void_ratio, sizeof(double)), 0) << x.name;
  }
}

// series.csv rows as column name -> value text (the stage column counts the case's own stages, and the
// rebuild count starts again in a new run: both left out).
std::vector<std::map<std::string, std::string>> series_rows(const std::string& path) {
  std::ifstream in(path);
  std::vector<std::string> header;
  std::vector<std::map<std::string, std::string>> rows;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    for (std::string c; std::getline(ss, c, ',');) cells.push_back(c);
    if (header.empty()) {
      header = cells;
      continue;
    }
    std::map<std::string, std::string> row;
    for (size_t i = 0; i < cells.size() && i < header.size(); ++i)
      if (header[i] != "stage" && header[i] != "rebuilds") row[header[i]] = cells[i];
    rows.push_back(row);
  }
  return rows;
}

// The branch's rows are the straight run's rows from the branch point on (after the settle end's own row).
void expect_series_continues(const std::string& straight_csv, const std::string& branch_csv) {
  const auto a = series_rows(straight_csv), b = series_rows(branch_csv);
  ASSERT_FALSE(b.empty());
  ASSERT_GT(a.size(), b.size());
  const size_t offset = a.size() - b.size();
  for (size_t i = 0; i < b.size(); ++i) ASSERT_EQ(a[offset + i], b[i]) << "row " << i << " of the branch";
  EXPECT_EQ(a[offset - 1].at("stage_end"), "1");  // the row before is the settle end's
}

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(accepted)";
}

}  // namespace

TEST(Branch, SettledOnceLoadedTwiceEachBranchEqualsItsStraightRunBitwise) {
  TempDir dir("branch");
  const std::string settled = dir.file("settled");
  // Settle once (a case of the settle stage alone).
  auto r = run_case(stack_case("", kRest), settled);
  ASSERT_TRUE(r->finished());
  ASSERT_TRUE(r->results().at(0).criterion_met);
  const std::string point = stage_end_path(settled, "rest");
  ASSERT_TRUE(std::filesystem::exists(point));
  EXPECT_EQ(restart_points(settled), (std::vector<std::string>{"rest", "checkpoint"}));
  const long long settle_steps = r->step();
  // The settled sample through programme A and through programme B, each branched from the settle end.
  auto branch_a = run_case(stack_case(from_run(settled, "rest"), programme_a()), dir.file("branch_a"));
  auto branch_b = run_case(stack_case(from_run(settled, "rest"), programme_b()), dir.file("branch_b"));
  ASSERT_TRUE(branch_a->finished());
  ASSERT_TRUE(branch_b->finished());
  ASSERT_EQ(branch_a->results().size(), 3u);  // load@10, load@20, unload@5
  ASSERT_EQ(branch_b->results().size(), 1u);
  EXPECT_GT(branch_a->step(), settle_steps);
  // The programmes differ, so the branches do: a branch is not a copy of its source.
  EXPECT_NE(branch_a->step(), branch_b->step());
  // The straight runs: settle and the programme in one case.
  auto straight_a = run_case(stack_case("", std::string(kRest) + programme_a()), dir.file("straight_a"));
  auto straight_b = run_case(stack_case("", std::string(kRest) + programme_b()), dir.file("straight_b"));
  expect_same_end(*straight_a, *branch_a);
  expect_same_end(*straight_b, *branch_b);
  expect_same_results(*straight_a, *branch_a, 1);
  expect_same_results(*straight_b, *branch_b, 1);
  expect_series_continues(dir.file("straight_a/series.csv"), dir.file("branch_a/series.csv"));
  expect_series_continues(dir.file("straight_b/series.csv"), dir.file("branch_b/series.csv"));
  // The settle end of the straight run is the same restart point, byte for byte in its state.
  const Checkpoint p0 = read_checkpoint(point), p1 = read_checkpoint(stage_end_path(dir.file("straight_a"), "rest"));
  EXPECT_TRUE(same_bytes(p0.state.pos, p1.state.pos));
  EXPECT_TRUE(same_bytes(p0.state.vel, p1.state.vel));
  EXPECT_TRUE(same_bytes(p0.state.angmom, p1.state.angmom));
  EXPECT_EQ(p0.progress.step, p1.progress.step);
  // Every stage end and every target end keeps its own restart point; a compress stage's end is its last target's.
  const std::string sa = dir.file("straight_a");
  // (in the order written; a stage end and its last target end share a step)
  EXPECT_EQ(restart_points(sa), (std::vector<std::string>{"rest", "load@10kPa", "load", "load@20kPa", "unload",
                                                          "unload@5kPa", "checkpoint"}));
  for (const std::string name : {"rest", "load@10kPa", "load@20kPa", "unload@5kPa"}) {
    const Checkpoint c = read_checkpoint(stage_end_path(sa, name));
    ASSERT_FALSE(c.progress.results.empty()) << name;
    EXPECT_EQ(c.progress.results.back().name, name);
  }
  EXPECT_EQ(read_text(stage_end_path(sa, "load")), read_text(stage_end_path(sa, "load@20kPa")));
  EXPECT_EQ(read_text(stage_end_path(sa, "unload")), read_text(sa + "/checkpoint.bin"));
  // A branch from a target end: unloading from 10 kPa instead of 20 kPa, continuing the straight run's clock.
  auto from_target = run_case(stack_case(from_run(sa, "load@10kPa"), compress_stage("unload", "[5.0]", 0.0)),
                              dir.file("from_target"));
  ASSERT_TRUE(from_target->finished());
  EXPECT_EQ(from_target->results().at(0).name, "unload@5kPa");
  EXPECT_GT(from_target->time(), read_checkpoint(stage_end_path(sa, "load@10kPa")).progress.time);
  // The run directory says where the branch came from.
  EXPECT_THAT(read_text(dir.file("branch_a/case.resolved.toml")),
              AllOf(HasSubstr("source = 'run'"), HasSubstr("from_point = 'rest'"), HasSubstr("# scene: "),
                    HasSubstr("rest.ckp of case 'stack'")));
}

TEST(Branch, FromTheCommandLineAndFromASnapshotTheSameAsFromTheRestartPoint) {
  TempDir dir("branch_cli");
  const std::string settled = dir.file("settled");
  // The settled sample, with HDF5 output: its stage end also writes snapshot_0000_rest.h5.
  std::string with_h5 = stack_case("", kRest);
  with_h5.replace(with_h5.find("hdf5 = false"), 12, "hdf5 = true");
  run_case(with_h5, settled);
  const std::string snapshot = settled + "/snapshot_0000_rest.h5";
  ASSERT_TRUE(std::filesystem::exists(snapshot));
  auto from_point = run_case(stack_case(from_run(settled, "rest"), programme_b()), dir.file("from_point"));
  // The snapshot holds the state in full double precision, the walls and the clock; at a settle end the servo
  // has no memory to lose, so this branch is the same.
  auto from_snapshot =
      run_case(stack_case("source = \"run\"\nfrom = \"" + snapshot + "\"", programme_b()), dir.file("from_snapshot"));
  expect_same_end(*from_point, *from_snapshot);
  expect_same_results(*from_point, *from_snapshot, 0);
  // claydem run CASE --from RUN:POINT on a case that lists its own platelets: the run's state replaces them.
  const std::string case_file = dir.file("b.toml"), out = dir.file("cli");
  write_text(case_file, stack_case("", programme_b()));
  const std::string cmd = std::string(CLAYDEM_BINARY) + " run '" + case_file + "' --from '" + settled +
                          ":rest' --threads 2 --backend cpu --out '" + out + "' > '" + dir.file("cli.log") + "' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << read_text(dir.file("cli.log"));
  EXPECT_THAT(read_text(out + "/case.resolved.toml"), AllOf(HasSubstr("source = 'run'"), HasSubstr("from_point = 'rest'")));
  EXPECT_EQ(read_text(out + "/final_poses.csv"), read_text(dir.file("from_point/final_poses.csv")));
  EXPECT_THAT(read_text(out + "/stages.csv"), HasSubstr("load@15kPa,compress,15,"));
}

TEST(Branch, ASourceThatDoesNotFitTheCaseIsRefusedNamingWhatDiffers) {
  TempDir dir("branch_refuse");
  const std::string settled = dir.file("settled");
  run_case(stack_case("", kRest), settled);
  auto error = [&](const std::string& scene, const std::string& extra = "") {
    return message_of([&] {
      Simulation s(experiment_case_from_text(stack_case(scene, programme_b()) + extra, "bad.toml"),
                   options(dir.file("never")));
    });
  };
  EXPECT_THAT(error(from_run(settled, "lod")),
              AllOf(HasSubstr("scene.from_point = \"lod\""), HasSubstr("no such restart point"), HasSubstr("\"rest\""),
                    HasSubstr("\"checkpoint\"")));
  EXPECT_THAT(error(from_run(dir.file("nowhere"), "rest")), AllOf(HasSubstr("scene.from"), HasSubstr("nowhere")));
  // Another template (the jitter seed), another container (diameter).
  EXPECT_THAT(error(from_run(settled, "rest"), "[platelet]\nseed = 99\n"), HasSubstr("another platelet template"));
  std::string wider = stack_case(from_run(settled, "rest"), programme_b());
  wider.replace(wider.find("diameter = 1.3"), 14, "diameter = 1.4");
  EXPECT_THAT(message_of([&] { Simulation s(experiment_case_from_text(wider, "bad.toml"), options(dir.file("never"))); }),
              AllOf(HasSubstr("wall #"), HasSubstr("radius"), HasSubstr("scene.container")));
  // The restart point file itself is accepted as scene.from, a point with it is not.
  EXPECT_EQ(error("source = \"run\"\nfrom = \"" + stage_end_path(settled, "rest") + "\""), "(accepted)");
  EXPECT_THAT(error("source = \"run\"\nfrom = \"" + stage_end_path(settled, "rest") + "\"\nfrom_point = \"rest\""),
              HasSubstr("is a file"));
  // scene.from belongs to source = "run".
  EXPECT_THAT(error("source = \"random\"\nplatelets = 3\nfrom = \"x\""), HasSubstr("scene.source = \"run\""));
  EXPECT_FALSE(std::filesystem::exists(dir.file("never")));
}

TEST(Branch, AResumeMayChangeTheStagesNotYetStartedButNotOneThatRan) {
  TempDir dir("resume_changed");
  const std::string run = dir.file("run");
  const std::string straight_case = stack_case("", std::string(kRest) + programme_a());
  // Stopped by a signal at a check inside the load stage.
  clear_stop_request();
  {
    RunOptions o = options(run);
    o.on_check = [](const Simulation& s) {
      if (s.progress().stage == 1 && s.progress().target == 1) request_stop(SIGTERM);
    };
    Simulation s(experiment_case_from_text(straight_case, "branch.toml"), o);
    s.open_output();
    s.run();
    ASSERT_TRUE(s.stopped());
    ASSERT_EQ(s.progress().stage, 1);
  }
  clear_stop_request();
  const std::string ck0 = read_text(run + "/checkpoint.bin"), csv0 = read_text(run + "/series.csv");
  auto refused = [&](const std::string& text, const std::vector<std::string>& parts) {
    const std::string m = message_of([&] {
      RunOptions o = options("");
      o.resume_dir = run;
      Simulation s(experiment_case_from_text(text, "branch.toml"), o);
      s.open_output();
    });
    for (const auto& p : parts) EXPECT_THAT(m, HasSubstr(p));
    EXPECT_EQ(read_text(run + "/checkpoint.bin"), ck0);
    EXPECT_EQ(read_text(run + "/series.csv"), csv0);
  };
  // The completed settle stage changed.
  std::string changed_rest = straight_case;
  changed_rest.replace(changed_rest.find("window = 2"), 10, "window = 3");
  refused(changed_rest, {"stages.0.window: 2 -> 3 (stage #1 rest)", "started stage(s) #1..#2", "#2 is running",
                         "Nothing was changed"});
  // The running load stage changed (a target it has not reached yet is still its programme).
  std::string changed_load = stack_case("", std::string(kRest) + compress_stage("load", "[10.0, 25.0]", 0.01) +
                                                compress_stage("unload", "[5.0]", 0.0));
  refused(changed_load, {"stages.1.targets", "(stage #2 load)"});
  // The law changed.
  refused(straight_case + "\n[law]\ncutoff = 0.011\n", {"law.cutoff"});
  // A stage removed below the running one's index.
  refused(stack_case("", kRest), {"the case declares 1 stage(s); the run has started 2"});
  // Accepted: the unload stage (not started) unloads to 8 kPa instead of 5, and the progress lines come less often.
  const std::string changed_case = stack_case("", std::string(kRest) + programme_a());
  std::string later = stack_case("", std::string(kRest) + compress_stage("load", "[10.0, 20.0]", 0.01) +
                                         compress_stage("unload", "[8.0]", 0.0));
  later.replace(later.find("progress_seconds = 1000"), 23, "progress_seconds = 2000");
  auto resumed = run_case(later, "", run);
  ASSERT_TRUE(resumed->finished());
  EXPECT_EQ(resumed->results().back().name, "unload@8kPa");
  // The same as a straight run of the changed case.
  auto straight = run_case(later, dir.file("straight"));
  expect_same_end(*straight, *resumed);
  expect_same_results(*straight, *resumed, 0);
  EXPECT_EQ(read_text(dir.file("straight/series.csv")), read_text(run + "/series.csv"));
  // case.resolved.toml is the case now run, and says what changed at which step.
  const std::string resolved = read_text(run + "/case.resolved.toml");
  EXPECT_THAT(resolved, AllOf(HasSubstr("# resumed at step"), HasSubstr("stages.2.targets: [ 5.0 ] -> [ 8.0 ]"),
                              HasSubstr("output.progress_seconds: 1000.0 -> 2000.0"), HasSubstr("targets = [ 8.0 ]")));
  // A finished run takes a stage appended to its case: the settled-only run continued by a load.
  const std::string settled = dir.file("settled");
  auto r = run_case(stack_case("", kRest), settled);
  ASSERT_TRUE(r->finished());
  auto continued = run_case(stack_case("", std::string(kRest) + programme_b()), "", settled);
  auto straight_b = run_case(stack_case("", std::string(kRest) + programme_b()), dir.file("straight_b"));
  ASSERT_TRUE(continued->finished());
  expect_same_end(*straight_b, *continued);
  expect_same_results(*straight_b, *continued, 0);
}

// A file key is resolved against the case file's folder, so `claydem run cases/x.toml` and `claydem run
// /abs/cases/x.toml` record two spellings of one source; a resume compares the files they name, and still
// refuses another file.
TEST(Branch, AResumeComparesFileKeysByTheFileTheyNameNotItsSpelling) {
  TempDir dir("resume_paths");
  const std::string source = dir.file("settled.h5"), other = dir.file("other.h5");
  write_text(source, "x");
  write_text(other, "y");
  const std::string relative = std::filesystem::relative(source).string();
  const std::string dotted = (std::filesystem::path(dir.file("")) / "." / "settled.h5").string();
  auto scene = [](const std::string& from) { return "[scene]\nsource = \"run\"\nfrom = \"" + from + "\"\n"; };
  EXPECT_TRUE(resume_conflicts(scene(relative), scene(source), 0).empty());
  EXPECT_TRUE(resume_conflicts(scene(source), scene(dotted), 0).empty());
  const auto changed = resume_conflicts(scene(relative), scene(other), 0);
  ASSERT_EQ(changed.size(), 1u);
  EXPECT_THAT(changed[0], AllOf(HasSubstr("scene.from"), HasSubstr("other.h5")));
  // A key that is not a file is compared as written.
  EXPECT_EQ(resume_conflicts("[run]\nname = \"a/./b\"\n", "[run]\nname = \"a/b\"\n", 0).size(), 0u);  // run.name may change
  EXPECT_EQ(resume_conflicts("[law]\nform = \"a/./b\"\n", "[law]\nform = \"a/b\"\n", 0).size(), 1u);
}

}  // namespace claydem::test
