// Bad input, row by row of docs/bad-input.md: each kind gets a message naming the file (and line or key) and
// what is allowed, and nothing is written. Rows already covered elsewhere are referenced in the doc; the tests
// here are the rows that had none. Every message is recorded as a test property (--gtest_output=xml shows it).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <filesystem>
#include <functional>
#include <sstream>

#include "case.hpp"
#include "case_reader.hpp"
#include "checkpoint.hpp"
#include "config_io.hpp"
#include "scene.hpp"
#include "simulation.hpp"
#include "test_helpers.hpp"

using ::testing::AllOf;
using ::testing::HasSubstr;

namespace claydem::test {

Case experiment_case_from_text(const std::string& text, const std::string& name);  // test_experiment.cpp

namespace {

std::string message_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    ::testing::Test::RecordProperty("message", e.what());
    return e.what();
  }
  return "(no error)";
}

// A case of one platelet set from a poses file, in the CI cylinder (2.4 um wide, 3 um high, both platens).
std::string file_case(const std::string& poses) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"poses\"\n[scene]\nsource = \"file\"\nposes_file = \"" << poses << "\"\n"
    << "[scene.container]\ntype = \"cylinder\"\ndiameter = 2.4\nheight = 3.0\ntop_platen = true\n"
    << "[time]\ndt = 5e-5\n[fidelity]\nbarriers = false\n"
    << "[[stages]]\ntype = \"settle\"\nname = \"s\"\nmax_time = 0.01\n";
  return o.str();
}

std::string explicit_case(const std::string& pos) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"explicit\"\n[scene]\nsource = \"explicit\"\n[[scene.platelet]]\npos = [0.0, 0.0, 1.0]\n"
    << "[[scene.platelet]]\npos = " << pos << "\n"
    << "[scene.container]\ntype = \"cylinder\"\ndiameter = 2.4\nheight = 3.0\n"
    << "[time]\ndt = 5e-5\n[fidelity]\nbarriers = false\n"
    << "[[stages]]\ntype = \"settle\"\nname = \"s\"\nmax_time = 0.01\n";
  return o.str();
}

std::string scene_error_of_case(const std::string& text) {
  return message_of([&] {
    Case c = experiment_case_from_text(text, "bad_input.toml");
    build_scene(c, make_template(c));
  });
}

}  // namespace

TEST(BadInput, PosesWithNonFiniteValuesAreRefusedWithLineAndColumn) {
  TempDir dir("bad_poses");
  const std::string head = "id,x,y,z,qw,qx,qy,qz\n0,0,0,1,1,0,0,0\n";
  struct Row {
    std::string line, column;
  };
  const std::vector<Row> rows = {{"1,0,nan,0.5,1,0,0,0", "y = 'nan'"},
                                 {"1,inf,0,0.5,1,0,0,0", "x = 'inf'"},
                                 {"1,0,0,-INF,1,0,0,0", "z = '-INF'"},
                                 {"1,0,0,0.5,nan,0,0,0", "qw = 'nan'"}};
  for (const auto& r : rows) {
    write_text(dir.file("p.csv"), head + r.line + "\n");
    EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("p.csv")); }),
                AllOf(HasSubstr("p.csv:3"), HasSubstr(r.column), HasSubstr("not a finite number")))
        << r.line;
  }
}

TEST(BadInput, PosesWithABadQuaternionOrIdAreRefused) {
  TempDir dir("bad_quat");
  const std::string head = "id,x,y,z,qw,qx,qy,qz\n";
  write_text(dir.file("zero.csv"), head + "0,0,0,1,0,0,0,0\n");
  EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("zero.csv")); }),
              AllOf(HasSubstr("zero.csv:2"), HasSubstr("not unit length (|q| = 0"), HasSubstr("1 +- 1e-3")));
  write_text(dir.file("long.csv"), head + "0,0,0,1,1,0,0,0.1\n");  // |q| = 1.005
  EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("long.csv")); }),
              AllOf(HasSubstr("long.csv:2"), HasSubstr("not unit length")));
  write_text(dir.file("ok.csv"), head + "0,0,0,1,1,0,0,0.01\n");  // |q| = 1.00005: accepted, normalised
  EXPECT_NO_THROW(read_poses_csv(dir.file("ok.csv")));
  write_text(dir.file("id.csv"), head + "1.5,0,0,1,1,0,0,0\n");
  EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("id.csv")); }), AllOf(HasSubstr("id.csv:2"), HasSubstr("whole number")));
  write_text(dir.file("neg.csv"), head + "-1,0,0,1,1,0,0,0\n");
  EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("neg.csv")); }), AllOf(HasSubstr("neg.csv:2"), HasSubstr("whole number")));
  write_text(dir.file("dup.csv"), head + "4,0,0,1,1,0,0,0\n4,0,0,2,1,0,0,0\n");
  EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("dup.csv")); }),
              AllOf(HasSubstr("dup.csv:3"), HasSubstr("repeats the id of line 2")));
}

TEST(BadInput, MissingEmptyOrTruncatedPosesFiles) {
  TempDir dir("bad_poses_files");
  EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("absent.csv")); }),
              AllOf(HasSubstr("absent.csv"), HasSubstr("cannot open")));
  write_text(dir.file("empty.csv"), "id,x,y,z,qw,qx,qy,qz\n");
  EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("empty.csv")); }), AllOf(HasSubstr("empty.csv"), HasSubstr("no platelets")));
  // Cut in the middle of the last line.
  write_text(dir.file("cut.csv"), "id,x,y,z,qw,qx,qy,qz\n0,0,0,1,1,0,0,0\n1,0.5,0.1,1.");
  EXPECT_THAT(message_of([&] { read_poses_csv(dir.file("cut.csv")); }),
              AllOf(HasSubstr("cut.csv:3"), HasSubstr("expected 8 columns"), HasSubstr("got 4")));
}

TEST(BadInput, PlateletOutsideItsContainerIsRefused) {
  TempDir dir("outside");
  const std::string head = "id,x,y,z,qw,qx,qy,qz\n0,0,0,1,1,0,0,0\n";
  // Flat platelet (radius 0.5 um) centred 0.9 um off the axis of a 1.2 um radius cylinder: its rim is 0.2 um
  // beyond the wall.
  write_text(dir.file("side.csv"), head + "1,0.9,0,2.0,1,0,0,0\n");
  EXPECT_THAT(scene_error_of_case(file_case(dir.file("side.csv"))),
              AllOf(HasSubstr("side.csv:3"), HasSubstr("platelet id 1"), HasSubstr("wall 'cylinder'"),
                    HasSubstr("not inside its container"), HasSubstr("r_min")));
  // Below the bottom platen (the issue's final pose z = -3.72).
  write_text(dir.file("below.csv"), head + "1,0,0,-3.72,1,0,0,0\n");
  EXPECT_THAT(scene_error_of_case(file_case(dir.file("below.csv"))),
              AllOf(HasSubstr("below.csv:3"), HasSubstr("wall 'bottom'")));
  // Above the top platen.
  write_text(dir.file("above.csv"), head + "1,0,0,2.99,1,0,0,0\n");
  EXPECT_THAT(scene_error_of_case(file_case(dir.file("above.csv"))),
              AllOf(HasSubstr("above.csv:3"), HasSubstr("wall 'top'")));
  // Lying flat on the bottom platen touching it (sphere gap 0 < r_min) is refused; 0.002 um above is fine.
  write_text(dir.file("touch.csv"), head + "1,0,0,0.02,1,0,0,0\n");
  EXPECT_THAT(scene_error_of_case(file_case(dir.file("touch.csv"))), AllOf(HasSubstr("touch.csv:3"), HasSubstr("wall 'bottom'")));
  write_text(dir.file("fine.csv"), head + "1,0,0,0.022,1,0,0,0\n");
  EXPECT_EQ(scene_error_of_case(file_case(dir.file("fine.csv"))), "(no error)");
  // The same rule for [[scene.platelet]].
  EXPECT_THAT(scene_error_of_case(explicit_case("[1.0, 0.0, 1.0]")),
              AllOf(HasSubstr("[[scene.platelet]] #2 pos"), HasSubstr("wall 'cylinder'")));
}

TEST(BadInput, TheIssuesNanPoseNoLongerRuns) {
  // The reproduction of issue 13: a poses file with nan for a coordinate was run and ended with the platelet
  // below the bottom platen. Now `claydem run` refuses it (exit 2, bad input) and writes nothing.
  TempDir dir("nan_cli");
  write_text(dir.file("p.csv"), "id,x,y,z,qw,qx,qy,qz\n0,0,0,1,1,0,0,0\n1,0,nan,0.5,1,0,0,0\n");
  write_text(dir.file("c.toml"), file_case(dir.file("p.csv")));
  const std::string out = dir.file("run"), log = dir.file("log.txt");
  const int status = std::system((std::string("'") + CLAYDEM_BINARY + "' run '" + dir.file("c.toml") + "' --backend cpu --out '" +
                                  out + "' > '" + log + "' 2>&1").c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2) << read_text(log);
  EXPECT_THAT(read_text(log), AllOf(HasSubstr("p.csv:3"), HasSubstr("y = 'nan'")));
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST(BadInput, PeriodicBoxTooShortForTheReach) {
  std::ostringstream o;
  o << "include = [\"" << CLAYDEM_SOURCE_DIR << "/cases/paper/laws/B.toml\"]\n"
    << "[run]\nname = \"short_box\"\n[scene]\nsource = \"explicit\"\n[[scene.platelet]]\npos = [0.0, 0.0, 0.0]\n"
    << "[scene.periodic]\nlo = [-1.0, -1.0, -1.0]\nhi = [1.0, 1.0, -0.9]\n"
    << "[time]\ndt = 5e-5\n[fidelity]\nbarriers = false\n[[stages]]\ntype = \"settle\"\nname = \"s\"\nmax_time = 0.01\n";
  EXPECT_THAT(scene_error_of_case(o.str()), AllOf(HasSubstr("bad_input.toml"), HasSubstr("periodic box is shorter"),
                                                  HasSubstr("along axis z")));
}

TEST(BadInput, MissingTruncatedOrEmptyTemplateFile) {
  TempDir dir("bad_template");
  EXPECT_THAT(message_of([&] { read_template_csv(dir.file("absent.csv")); }),
              AllOf(HasSubstr("absent.csv"), HasSubstr("cannot open")));
  write_text(dir.file("cut.csv"), "x,y,z,radius,kind\n0,0,0,0.02,face\n0.1,0,0,0.0");
  EXPECT_THAT(message_of([&] { read_template_csv(dir.file("cut.csv")); }),
              AllOf(HasSubstr("cut.csv:3"), HasSubstr("expected x,y,z,radius,kind")));
  write_text(dir.file("nan.csv"), "x,y,z,radius,kind\n0,nan,0,0.02,face\n");
  EXPECT_THAT(message_of([&] { read_template_csv(dir.file("nan.csv")); }), AllOf(HasSubstr("nan.csv:2"), HasSubstr("finite")));
}

TEST(BadInput, TruncatedCaseFileNamesFileAndLine) {
  TempDir dir("cut_case");
  const std::string full = read_text(std::string(CLAYDEM_SOURCE_DIR) + "/cases/demo/demo.toml");
  // Cut inside a string value: a syntax error at the last line.
  const auto at = full.find("type = \"settle\"");
  ASSERT_NE(at, std::string::npos);
  write_text(dir.file("cut.toml"), full.substr(0, at + 10));
  const int last_line = 1 + static_cast<int>(std::count(full.begin(), full.begin() + at, '\n'));
  EXPECT_THAT(message_of([&] { read_case_file(dir.file("cut.toml")); }),
              HasSubstr("cut.toml:" + std::to_string(last_line) + ":"));
  // Cut before any stage: the stage list is missing.
  const auto st = full.find("[[stages]]");
  // Cut before any stage: a case without stages is valid (calibration, analysis), but `claydem run` refuses
  // it (exit 2) and writes nothing.
  write_text(dir.file("nostages.toml"), full.substr(0, st));
  const std::string out = dir.file("run"), log = dir.file("log.txt");
  const int status = std::system((std::string("'") + CLAYDEM_BINARY + "' run '" + dir.file("nostages.toml") +
                                  "' --backend cpu --out '" + out + "' > '" + log + "' 2>&1").c_str());
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 2);
  EXPECT_THAT(read_text(log), AllOf(HasSubstr("nostages.toml"), HasSubstr("declares no [[stages]]")));
  ::testing::Test::RecordProperty("message_nostages", read_text(log));
  EXPECT_FALSE(std::filesystem::exists(out));
}

TEST(BadInput, ResumeFromAMissingOrTruncatedCheckpoint) {
  TempDir dir("bad_resume");
  // --resume of a directory that does not exist.
  {
    write_text(dir.file("p.csv"), "id,x,y,z,qw,qx,qy,qz\n0,0,0,1,1,0,0,0\n");
    RunOptions o;
    o.backend = "cpu";
    o.quiet = true;
    o.resume_dir = dir.file("nowhere");
    Simulation sim(experiment_case_from_text(file_case(dir.file("p.csv")), "resume.toml"), o);
    EXPECT_THAT(message_of([&] { sim.open_output(); }), AllOf(HasSubstr("nowhere"), HasSubstr("no such run directory")));
  }
  // A checkpoint cut short (a copy that stopped half way): refused, and the file is left as it was.
  {
    std::filesystem::create_directories(dir.file("run"));
    Checkpoint c;
    c.state.add({0, 0, 1}, Quat{1, 0, 0, 0});
    const std::string bytes = encode_checkpoint(c);
    write_text(dir.file("run/checkpoint.bin"), bytes.substr(0, bytes.size() / 2));
    RunOptions o;
    o.backend = "cpu";
    o.quiet = true;
    o.resume_dir = dir.file("run");
    Simulation sim(experiment_case_from_text(file_case(dir.file("p.csv")), "resume.toml"), o);
    EXPECT_THAT(message_of([&] { sim.open_output(); }), AllOf(HasSubstr("checkpoint.bin"), HasSubstr("truncated")));
    EXPECT_EQ(read_text(dir.file("run/checkpoint.bin")), bytes.substr(0, bytes.size() / 2));
  }
}

}  // namespace claydem::test
