// The command line, run as a user runs it (the built claydem binary): a bad case exits non-zero, names the file
// and key, and writes nothing; a tiny good case writes its run directory; `claydem platelet` prints the template.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "output.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;
using ::testing::AllOf;
using ::testing::HasSubstr;

namespace {

struct CliResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};

CliResult run_claydem(const std::string& args, const TempDir& dir) {
  const std::string log = dir.file("cli.log");
  const std::string cmd = std::string("'") + CLAYDEM_BINARY + "' " + args + " > '" + log + "' 2>&1";
  const int status = std::system(cmd.c_str());
  CliResult r;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  r.output = read_text(log);
  return r;
}

// Two platelets in free space, a fixed step, 20 steps: a second or so including start-up.
const std::string kTinyCase = R"(# tiny CLI case; units um, pg, us, nN
[run]
name = "tiny"

)" + std::string(test::kSmallCaseLaw) + R"(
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
progress_seconds = 100.0
)";

std::string replace_once(std::string s, const std::string& from, const std::string& to) {
  const auto p = s.find(from);
  EXPECT_NE(p, std::string::npos) << "test bug: " << from;
  if (p != std::string::npos) s.replace(p, from.size(), to);
  return s;
}

}  // namespace

TEST(Cli, BadCaseExitsNonZeroAndWritesNothing) {
  TempDir dir("cli_bad");
  const std::string out = dir.file("run_out");
  struct Bad {
    std::string text, key;
  };
  const std::vector<Bad> bad = {
      {replace_once(kTinyCase, "[time]\ndt = 1e-4", "[time]\ndt = 1e-4\nfactr = 0.1"), "time.factr"},
      {replace_once(kTinyCase, "[law.FF]\nA = 0.45\n", "[law.FF]\n"), "law.FF.A"},
      {replace_once(kTinyCase, "dt = 1e-4", "dt = \"small\""), "time.dt"},
      {replace_once(kTinyCase, "[run]\n", "[run]\n[platelet]\ndensity = 2600\n"), "platelet.density"},
      {replace_once(kTinyCase, "type = \"settle\"", "type = \"shake\""), "[[stages]] #1"},
  };
  for (const auto& b : bad) {
    write_text(dir.file("bad.toml"), b.text);
    const CliResult r = run_claydem("run '" + dir.file("bad.toml") + "' --out '" + out + "' --threads 1 --backend cpu", dir);
    EXPECT_NE(r.exit_code, 0) << b.key;
    EXPECT_THAT(r.output, AllOf(HasSubstr("bad.toml"), HasSubstr(b.key), HasSubstr("error"))) << b.key;
    EXPECT_FALSE(std::filesystem::exists(out)) << b.key << ": the run directory was created";
  }
  // A case that reads well but whose scene cannot be built (36 platelets in a 0.5 um cylinder) also writes nothing.
  std::string random_case = kTinyCase.substr(0, kTinyCase.find("[scene]")) +
                            "[scene]\nsource = \"random\"\nplatelets = 36\n[scene.container]\ntype = \"cylinder\"\n"
                            "diameter = 0.5\nheight = 0.5\n" +
                            kTinyCase.substr(kTinyCase.find("[time]"));
  write_text(dir.file("scene.toml"), random_case);
  const CliResult r = run_claydem("run '" + dir.file("scene.toml") + "' --out '" + out + "' --threads 1 --backend cpu", dir);
  EXPECT_NE(r.exit_code, 0);
  EXPECT_THAT(r.output, AllOf(HasSubstr("scene.toml"), HasSubstr("container")));
  EXPECT_FALSE(std::filesystem::exists(out));
  // A bad --set override: same.
  write_text(dir.file("good.toml"), kTinyCase);
  const CliResult s = run_claydem("run '" + dir.file("good.toml") + "' --out '" + out + "' --backend cpu --set physics.gravity=10", dir);
  EXPECT_NE(s.exit_code, 0);
  EXPECT_THAT(s.output, AllOf(HasSubstr("physics.gravity"), HasSubstr("um/us^2")));
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST(Cli, TinyRunWritesItsOutputs) {
  TempDir dir("cli_run");
  const std::string out = dir.file("run_out");
  write_text(dir.file("tiny.toml"), kTinyCase);
  const CliResult r = run_claydem("run '" + dir.file("tiny.toml") + "' --out '" + out + "' --threads 1 --backend cpu", dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  for (const char* f : {"case.resolved.toml", "series.csv", "series.h5", "template.csv", "initial_poses.csv",
                        "final_poses.csv"})
    EXPECT_TRUE(std::filesystem::exists(out + "/" + f)) << f;
  EXPECT_THAT(read_text(out + "/case.resolved.toml"), AllOf(HasSubstr("tiny"), HasSubstr("units")));
  // The series has a header and rows; the snapshot holds both platelets, moved by the run.
  const std::string series = read_text(out + "/series.csv");
  EXPECT_THAT(series, HasSubstr("kinetic_energy_fJ"));
  EXPECT_GE(std::count(series.begin(), series.end(), '\n'), 3);
  std::string snap;
  for (const auto& e : std::filesystem::directory_iterator(out))
    if (e.path().filename().string().rfind("snapshot_", 0) == 0) snap = e.path().string();
  ASSERT_FALSE(snap.empty()) << "no snapshot written";
  const Snapshot s = read_snapshot_h5(snap);
  ASSERT_EQ(s.state.count(), 2);
  EXPECT_EQ(s.case_name, "tiny");
  EXPECT_GT(s.step, 0);
  EXPECT_NE(s.state.pos[1].z, 0.046);  // it moved
  // A second run into the same directory refuses to overwrite it.
  const CliResult again = run_claydem("run '" + dir.file("tiny.toml") + "' --out '" + out + "' --threads 1 --backend cpu", dir);
  EXPECT_NE(again.exit_code, 0);
  EXPECT_THAT(again.output, HasSubstr("holds a run already"));
}

TEST(Cli, SecondStopSignalQuitsAtOnce) {
  // The first Ctrl-C asks for a checkpoint at the next check, which here is ~1e6 steps away; the second must
  // quit at once (exit 130) and say that the last checkpoint is left as it was.
  TempDir dir("cli_signal");
  const std::string out = dir.file("run_out");
  std::string slow = replace_once(kTinyCase, "name = \"short\"\nmax_time = 0.002", "name = \"slow\"\nmax_time = 1000.0\ncheck_interval = 100.0");
  write_text(dir.file("slow.toml"), slow);
  const std::string log = dir.file("run.log"), rc = dir.file("rc.txt");
  const std::string script =
      std::string("'") + CLAYDEM_BINARY + "' run '" + dir.file("slow.toml") + "' --out '" + out +
      "' --threads 1 --backend cpu > '" + log + "' 2>&1 & p=$!; "
      // Wait (up to 60 s) until the stage has begun, i.e. the handlers are installed.
      "for i in $(seq 600); do grep -q '^\\[slow\\]' '" + log + "' && break; sleep 0.1; done; "
      "kill -INT $p; sleep 0.5; kill -INT $p; wait $p; echo $? > '" + rc + "'\n";
  write_text(dir.file("signal.sh"), script);
  ASSERT_EQ(std::system(("bash '" + dir.file("signal.sh") + "'").c_str()), 0);
  const std::string output = read_text(log);
  EXPECT_EQ(read_text(rc), "130\n") << output;
  EXPECT_THAT(output, AllOf(HasSubstr("stop requested"), HasSubstr("second stop signal")));
}

TEST(Cli, PlateletCommandPrintsTheTemplate) {
  TempDir dir("cli_platelet");
  const CliResult r =
      run_claydem("platelet --csv '" + dir.file("t.csv") + "' --vtk '" + dir.file("t.vtk") + "'", dir);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, AllOf(HasSubstr("781 total"), HasSubstr("631 face"), HasSubstr("150 edge"),
                              HasSubstr("0.0675"), HasSubstr("inertia")));
  EXPECT_TRUE(std::filesystem::exists(dir.file("t.csv")));
  EXPECT_TRUE(std::filesystem::exists(dir.file("t.vtk")));
}
