// Checkpoints: format round trip, damage detection, a run interrupted by a signal and resumed ends bitwise
// identical to an uninterrupted one (CPU backend, double precision, fixed thread count), and a checkpoint whose
// started stages the case changes, or a damaged one, is refused with nothing overwritten.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <csignal>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "case.hpp"
#include "checkpoint.hpp"
#include "simulation.hpp"
#include "test_helpers.hpp"

using ::testing::HasSubstr;

namespace claydem::test {

std::string experiment_stack_case(const std::string& stages, const std::string& extra);  // test_experiment.cpp
Case experiment_case_from_text(const std::string& text, const std::string& name);
extern const char* kStackStages;

namespace {

std::string slurp_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void spit(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

Checkpoint sample_checkpoint() {
  Checkpoint c;
  c.case_hash = 0x1234;
  c.template_hash = 0x5678;
  c.case_name = "x";
  c.threads = 2;
  c.backend = "cpu";
  c.progress.step = 42;
  c.progress.time = 0.1 + 0.2;  // not exactly representable: must survive bit for bit
  c.progress.stage = 1;
  c.progress.target = 3;
  c.progress.servo.speed = -1.0 / 3.0;
  c.progress.servo.sigma_filtered = 0.2 / 3.0;
  StageResult r;
  r.name = "load@0.1kPa";
  r.type = "compress";
  r.target = 0.1;
  r.steps = 7;
  c.progress.results.push_back(r);
  c.state.add({1.0 / 7, 2, 3}, normalized(Quat{0.9, 0.1, 0.2, 0.3}));
  c.state.vel[0] = {1e-300, -0.0, 3.14159};
  Wall w;
  w.name = "top";
  w.point = {0, 0, 2.5};
  w.normal = {0, 0, -1};
  w.speed = 0.0123;
  c.walls.push_back(w);
  return c;
}

std::string stack_case_text() { return experiment_stack_case(kStackStages, ""); }

RunOptions options(const std::string& dir) {
  RunOptions o;
  o.backend = "cpu";  // the CPU engine's exact-resume contract (the GPU has its own tests)
  o.quiet = true;
  o.threads = 2;
  o.out_dir = dir;
  return o;
}

void expect_same_state(Simulation& a, Simulation& b) {
  PlateletState sa, sb;
  a.backend().download(sa);
  b.backend().download(sb);
  ASSERT_EQ(sa.count(), sb.count());
  const size_t n = sa.pos.size();
  EXPECT_EQ(std::memcmp(sa.pos.data(), sb.pos.data(), n * sizeof(Vec3)), 0) << "positions differ";
  EXPECT_EQ(std::memcmp(sa.quat.data(), sb.quat.data(), n * sizeof(Quat)), 0) << "orientations differ";
  EXPECT_EQ(std::memcmp(sa.vel.data(), sb.vel.data(), n * sizeof(Vec3)), 0) << "velocities differ";
  EXPECT_EQ(std::memcmp(sa.angmom.data(), sb.angmom.data(), n * sizeof(Vec3)), 0) << "angular momenta differ";
  EXPECT_EQ(std::memcmp(sa.force.data(), sb.force.data(), n * sizeof(Vec3)), 0) << "forces differ";
  const auto wa = a.backend().walls(), wb = b.backend().walls();
  ASSERT_EQ(wa.size(), wb.size());
  for (size_t i = 0; i < wa.size(); ++i) {
    EXPECT_EQ(std::memcmp(&wa[i].point, &wb[i].point, sizeof(Vec3)), 0) << wa[i].name;
    EXPECT_EQ(std::memcmp(&wa[i].speed, &wb[i].speed, sizeof(double)), 0) << wa[i].name;
  }
  EXPECT_EQ(a.step(), b.step());
  EXPECT_EQ(std::memcmp(&a.progress().time, &b.progress().time, sizeof(double)), 0);
}

}  // namespace

TEST(Checkpoint, RoundTripIsExact) {
  const Checkpoint c = sample_checkpoint();
  const std::string bytes = encode_checkpoint(c);
  const Checkpoint d = decode_checkpoint(bytes, "mem");
  EXPECT_EQ(encode_checkpoint(d), bytes);
  EXPECT_EQ(d.progress.step, 42);
  EXPECT_EQ(d.progress.time, 0.1 + 0.2);
  EXPECT_EQ(d.progress.results.at(0).name, "load@0.1kPa");
  EXPECT_EQ(d.walls.at(0).speed, 0.0123);
  EXPECT_EQ(d.state.vel[0].x, 1e-300);
  EXPECT_EQ(d.progress.servo.sigma_filtered, 0.2 / 3.0);
}

// A checkpoint of format version 2 (before the servo's stress filter; a kept run of session 7's loading study)
// still reads: its fields as written, the filter restarting (NaN), and it is written anew as the current version.
TEST(Checkpoint, VersionTwoFilesStillRead) {
  const std::string path =
      std::string(CLAYDEM_SOURCE_DIR) + "/bench/study_runs/loading_ci/B_base__dt_x_1-1e-6/checkpoint.bin";
  const std::string bytes = slurp_file(path);
  std::uint32_t version = 0;
  ASSERT_GT(bytes.size(), 12u);
  std::memcpy(&version, bytes.data() + 8, sizeof(version));
  ASSERT_EQ(version, 2u) << path;
  const Checkpoint c = read_checkpoint(path);
  EXPECT_TRUE(std::isnan(c.progress.servo.sigma_filtered));
  EXPECT_EQ(c.progress.stage, 0);  // stopped at the first load target, 0.2 kPa
  EXPECT_EQ(c.progress.target, 0);
  EXPECT_GT(c.progress.step, 3000000);
  EXPECT_EQ(c.state.count(), 31);
  EXPECT_GT(c.progress.servo.ks, 0.0);
  const std::string again = encode_checkpoint(c);
  std::memcpy(&version, again.data() + 8, sizeof(version));
  EXPECT_EQ(version, kCheckpointFormatVersion);
  EXPECT_EQ(again.size(), bytes.size() + sizeof(double));  // the one new field
  const Checkpoint d = decode_checkpoint(again, "mem");
  EXPECT_EQ(d.progress.step, c.progress.step);
  EXPECT_EQ(std::memcmp(d.state.pos.data(), c.state.pos.data(), c.state.pos.size() * sizeof(Vec3)), 0);
  // A version this claydem does not know is refused, naming both.
  std::string future = bytes;
  const std::uint32_t v9 = 9;
  std::memcpy(future.data() + 8, &v9, sizeof(v9));
  try {
    decode_checkpoint(future, "future.bin");
    ADD_FAILURE() << "version 9 was read";
  } catch (const CheckpointError& e) {
    EXPECT_THAT(e.what(), HasSubstr("future.bin: checkpoint format version 9, this claydem reads 2 to 3"));
  }
}

TEST(Checkpoint, DamageIsDetected) {
  const std::string bytes = encode_checkpoint(sample_checkpoint());
  std::string flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x10;
  EXPECT_THROW(
      {
        try {
          decode_checkpoint(flipped, "ck.bin");
        } catch (const CheckpointError& e) {
          EXPECT_THAT(std::string(e.what()), HasSubstr("checksum"));
          EXPECT_THAT(std::string(e.what()), HasSubstr("ck.bin"));
          throw;
        }
      },
      CheckpointError);
  try {
    decode_checkpoint(bytes.substr(0, bytes.size() - 9), "ck.bin");
    ADD_FAILURE() << "truncated checkpoint accepted";
  } catch (const CheckpointError& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("truncated"));
  }
  try {
    decode_checkpoint("hello, this is not a checkpoint at all", "ck.bin");
    ADD_FAILURE() << "garbage accepted";
  } catch (const CheckpointError& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("not a claydem checkpoint"));
  }
}

TEST(Checkpoint, InterruptedAndResumedRunIsBitwiseIdentical) {
  TempDir dir("resume");
  const std::string full = dir.file("full"), part = dir.file("part");
  // Uninterrupted.
  Simulation a(experiment_case_from_text(stack_case_text(), "stack.toml"), options(full));
  a.open_output();
  a.run();
  ASSERT_TRUE(a.finished());
  const long long total = a.step();
  ASSERT_GT(total, 1000);
  // Interrupted by a real SIGINT in the middle of the loading stage, then resumed in a new Simulation.
  clear_stop_request();
  install_stop_handlers();
  const long long stop_after = a.results().at(0).steps + a.results().at(1).steps / 2;
  {
    RunOptions o = options(part);
    o.on_check = [&](const Simulation& s) {
      if (s.step() >= stop_after && !stop_request()) std::raise(SIGINT);
    };
    Simulation b(experiment_case_from_text(stack_case_text(), "stack.toml"), o);
    b.open_output();
    b.run();
    EXPECT_TRUE(b.stopped());
    EXPECT_FALSE(b.finished());
    EXPECT_GE(b.step(), stop_after);
    EXPECT_LT(b.step(), total);
  }
  std::signal(SIGINT, SIG_DFL);
  clear_stop_request();
  ASSERT_TRUE(std::filesystem::exists(part + "/checkpoint.bin"));
  RunOptions o = options("");
  o.resume_dir = part;
  Simulation c(experiment_case_from_text(stack_case_text(), "stack.toml"), o);
  c.open_output();
  c.run();
  ASSERT_TRUE(c.finished());
  expect_same_state(a, c);
  ASSERT_EQ(a.results().size(), c.results().size());
  for (size_t i = 0; i < a.results().size(); ++i) {
    EXPECT_EQ(a.results()[i].name, c.results()[i].name);
    EXPECT_EQ(a.results()[i].steps, c.results()[i].steps);
  }
  // The series, written in two sessions, equals the uninterrupted one row for row.
  EXPECT_EQ(slurp_file(full + "/series.csv"), slurp_file(part + "/series.csv"));
}

TEST(Checkpoint, ChangedCaseOrDamagedCheckpointIsRefusedAndNothingOverwritten) {
  TempDir dir("refuse");
  const std::string run = dir.file("run");
  {
    // A run stopped at its first check.
    clear_stop_request();
    RunOptions o = options(run);
    o.on_check = [](const Simulation&) { request_stop(SIGTERM); };
    Simulation s(experiment_case_from_text(stack_case_text(), "stack.toml"), o);
    s.open_output();
    s.run();
    ASSERT_TRUE(s.stopped());
    clear_stop_request();
  }
  const std::string ck = run + "/checkpoint.bin", csv = run + "/series.csv";
  const std::string ck0 = slurp_file(ck), csv0 = slurp_file(csv);
  auto refused = [&](const std::string& text, const std::string& what) {
    RunOptions o = options("");
    o.resume_dir = run;
    try {
      Simulation s(experiment_case_from_text(text, "stack.toml"), o);
      s.open_output();
      ADD_FAILURE() << "resume accepted (" << what << ")";
    } catch (const CheckpointError& e) {
      EXPECT_THAT(std::string(e.what()), HasSubstr(what));
    }
    EXPECT_EQ(slurp_file(ck), ck0);
    EXPECT_EQ(slurp_file(csv), csv0);
  };
  // A changed key of the stage that was running (later stages may change: tests/test_branch.cpp).
  std::string other = stack_case_text();
  other.replace(other.find("window = 2"), 10, "window = 3");
  refused(other, "stages.0.window: 2 -> 3 (stage #1 rest)");
  // Another template: a different jitter seed.
  refused(stack_case_text() + "\n[platelet]\nseed = 99\n", "platelet.seed: 20220101 -> 99");
  // A damaged checkpoint (one byte changed), then a truncated one.
  std::string bad = ck0;
  bad[bad.size() / 3] ^= 0x01;
  spit(ck, bad);
  const std::string ck_bad = slurp_file(ck);
  {
    RunOptions o = options("");
    o.resume_dir = run;
    Simulation s(experiment_case_from_text(stack_case_text(), "stack.toml"), o);
    try {
      s.open_output();
      ADD_FAILURE() << "damaged checkpoint accepted";
    } catch (const CheckpointError& e) {
      EXPECT_THAT(std::string(e.what()), HasSubstr("damaged"));
    }
    EXPECT_EQ(slurp_file(ck), ck_bad);
    EXPECT_EQ(slurp_file(csv), csv0);
  }
  spit(ck, ck0.substr(0, 100));
  {
    RunOptions o = options("");
    o.resume_dir = run;
    Simulation s(experiment_case_from_text(stack_case_text(), "stack.toml"), o);
    EXPECT_THROW(s.open_output(), CheckpointError);
    EXPECT_EQ(slurp_file(csv), csv0);
  }
  // A new run into the same directory is refused too (it holds a run).
  {
    Simulation s(experiment_case_from_text(stack_case_text(), "stack.toml"), options(run));
    EXPECT_THROW(s.open_output(), std::runtime_error);
  }
}

}  // namespace claydem::test
