// Faults a week-long run must survive (issue 13): the claydem binary killed with SIGKILL at random moments, and
// at the moment it creates the temporary of its k-th checkpoint write (k spread over the whole run), resumes
// from its last complete checkpoint and ends bitwise identical to an uninterrupted run; a full disk stops the
// run clearly and leaves the previous checkpoint intact; an unwritable output is refused with the path and the
// reason; SIGTERM ends the run with a checkpoint at the next check.
//
// The case: three platelets stacked on the bottom platen (test_experiment.cpp), a short settle and two load
// targets, a check every 200 steps and a checkpoint at every check (interval_seconds = 0.001), one thread.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <poll.h>
#include <sys/inotify.h>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <random>
#include <thread>

#include "checkpoint.hpp"
#include "test_helpers.hpp"

extern char** environ;

using ::testing::AllOf;
using ::testing::AnyOf;
using ::testing::HasSubstr;

namespace claydem::test {

std::string experiment_stack_case(const std::string& stages, const std::string& extra);  // test_experiment.cpp

namespace {

const char* kKillStages = R"(
[[stages]]
type = "settle"
name = "rest"
max_time = 0.03
check_interval = 0.01
scale_factor = 0.5
scale_interval = 0.01
ke_per_platelet = 1e-12
max_speed = 1e-9
window = 2

[[stages]]
type = "compress"
name = "load"
targets = [10.0, 20.0]
max_time = 0.04
check_interval = 0.01
local_damping = 0.2
tolerance = 0.05
unbalanced = 0.05
consecutive = 3
approach_gap = 0.01
servo = { alpha = 0.5, speed_fraction = 0.1, interval = 20 }
)";

std::string kill_case_text() {
  std::string s = experiment_stack_case(kKillStages, "");
  const std::string from = "interval_seconds = 0\n";
  s.replace(s.find(from), from.size(), "interval_seconds = 0.001\n");
  return s;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// Starts `claydem run CASE --out DIR [extra]` with stdout and stderr to DIR.log; returns the pid.
pid_t spawn_run(const std::string& case_file, const std::string& dir, const std::string& extra = "") {
  const std::string cmd = std::string("exec '") + CLAYDEM_BINARY + "' run '" + case_file + "' --out '" + dir +
                          "' --threads 1 --backend cpu " + extra + " > '" + dir + ".log' 2>&1";
  const char* argv[] = {"/bin/sh", "-c", cmd.c_str(), nullptr};
  pid_t pid = -1;
  EXPECT_EQ(posix_spawn(&pid, "/bin/sh", nullptr, nullptr, const_cast<char**>(argv), environ), 0);
  return pid;
}

int wait_exit(pid_t pid, int* signal_number = nullptr) {
  int status = 0;
  waitpid(pid, &status, 0);
  if (signal_number) *signal_number = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

int run_cli(const std::string& args, const std::string& log) {
  const int status =
      std::system((std::string("'") + CLAYDEM_BINARY + "' " + args + " > '" + log + "' 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

bool has_temporaries(const std::string& dir) {
  if (!std::filesystem::exists(dir)) return false;
  for (const auto& e : std::filesystem::directory_iterator(dir))
    if (e.path().filename().string().find(".tmp.") != std::string::npos) return true;
  return false;
}

// Runs `claydem run` into DIR (created here, empty, so that it can be watched before the run starts) and
// counts the checkpoint temporaries it creates (inotify); with kill_at > 0, sends SIGKILL the moment the
// kill_at-th one appears. Returns the number seen; *killed tells whether the kill was sent.
int watch_checkpoint_writes(const std::string& case_file, const std::string& dir, int kill_at, bool* killed) {
  std::filesystem::create_directories(dir);
  const int fd = inotify_init1(IN_CLOEXEC | IN_NONBLOCK);
  EXPECT_GE(fd, 0);
  EXPECT_GE(inotify_add_watch(fd, dir.c_str(), IN_CREATE), 0);
  const pid_t pid = spawn_run(case_file, dir);
  int seen = 0;
  *killed = false;
  alignas(inotify_event) char buf[8192];
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (poll(&p, 1, 20) > 0) {
      const ssize_t n = read(fd, buf, sizeof buf);
      for (ssize_t at = 0; at < n;) {
        const auto* e = reinterpret_cast<const inotify_event*>(buf + at);
        if (e->len && std::strncmp(e->name, "checkpoint.bin.tmp.", 19) == 0 && ++seen == kill_at) {
          kill(pid, SIGKILL);
          *killed = true;
        }
        at += sizeof(inotify_event) + e->len;
      }
      if (*killed) break;
    }
    int status = 0;
    if (waitpid(pid, &status, WNOHANG) == pid) {
      close(fd);
      EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << read_text(dir + ".log");
      return seen;
    }
  }
  close(fd);
  wait_exit(pid);
  return seen;
}

// The kill case written into DIR and run once uninterrupted into DIR/ref: the end a resumed run must equal.
std::string write_case_and_reference(const TempDir& dir) {
  const std::string case_file = dir.file("kill.toml");
  write_text(case_file, kill_case_text());
  EXPECT_EQ(run_cli("run '" + case_file + "' --out '" + dir.file("ref") + "' --threads 1 --backend cpu", dir.file("ref.log")), 0);
  return case_file;
}

// Starts the case into RUN and returns once its first checkpoint exists: its stop handlers are installed and it
// is in its stages (the caller asserts that the checkpoint appeared).
pid_t spawn_until_first_checkpoint(const std::string& case_file, const std::string& run) {
  const pid_t pid = spawn_run(case_file, run);
  for (int i = 0; i < 600 && !std::filesystem::exists(run + "/checkpoint.bin"); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  return pid;
}

}  // namespace

TEST(Kill, SigkillAtRandomMomentsResumesWithNothingLost) {
  TempDir dir("kill");
  const std::string case_file = dir.file("kill.toml");
  write_text(case_file, kill_case_text());
  // The uninterrupted reference.
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(run_cli("run '" + case_file + "' --out '" + dir.file("ref") + "' --threads 1 --backend cpu", dir.file("ref.log")), 0)
      << read_text(dir.file("ref.log"));
  const double run_seconds = seconds_since(t0);
  const std::string ref_series = read_text(dir.file("ref/series.csv"));
  const std::string ref_final = read_text(dir.file("ref/final_poses.csv"));
  ASSERT_FALSE(ref_final.empty());

  std::mt19937 rng(20261215);
  std::uniform_real_distribution<double> when(0.02, 0.9);
  const int kills = 20;
  int with_checkpoint = 0, during_write = 0, before_first = 0, finished_first = 0;
  for (int k = 0; k < kills; ++k) {
    const std::string run = dir.file("run" + std::to_string(k));
    const double delay = when(rng) * run_seconds;
    const pid_t pid = spawn_run(case_file, run);
    std::this_thread::sleep_for(std::chrono::duration<double>(delay));
    kill(pid, SIGKILL);
    int sig = 0;
    const int code = wait_exit(pid, &sig);
    if (sig != SIGKILL) {  // it had finished: nothing to resume
      EXPECT_EQ(code, 0);
      ++finished_first;
      continue;
    }
    const bool tmp = has_temporaries(run);
    const bool ckpt = std::filesystem::exists(run + "/checkpoint.bin");
    const std::string log = run + ".resume.log";
    const int rc = run_cli("run '" + case_file + "' --resume '" + run + "' --threads 1 --backend cpu", log);
    if (!ckpt) {
      // Killed before the first checkpoint: the resume is refused with a clear message, nothing changed.
      ++before_first;
      EXPECT_NE(rc, 0);
      if (std::filesystem::exists(run)) EXPECT_THAT(read_text(log), HasSubstr("no checkpoint to resume from")) << read_text(log);
      continue;
    }
    ++with_checkpoint;
    during_write += tmp ? 1 : 0;
    ASSERT_EQ(rc, 0) << "kill " << k << " after " << delay << " s:\n" << read_text(log);
    EXPECT_EQ(read_text(run + "/series.csv"), ref_series) << "kill " << k << " after " << delay << " s";
    EXPECT_EQ(read_text(run + "/final_poses.csv"), ref_final) << "kill " << k << " after " << delay << " s";
    EXPECT_FALSE(has_temporaries(run)) << "the resume leaves no debris of the interrupted write";
    std::filesystem::remove_all(run);
  }
  RecordProperty("run_seconds", std::to_string(run_seconds));
  RecordProperty("kills", kills);
  RecordProperty("resumed_from_a_checkpoint", with_checkpoint);
  RecordProperty("killed_during_an_atomic_write", during_write);
  RecordProperty("killed_before_the_first_checkpoint", before_first);
  RecordProperty("finished_before_the_kill", finished_first);
  std::cout << "[kill] " << kills << " kills over a " << run_seconds << " s run: " << with_checkpoint
            << " resumed from a checkpoint (" << during_write << " killed while a temporary existed), " << before_first
            << " before the first checkpoint, " << finished_first << " finished first\n";
  // Most kills must land in the run with a checkpoint behind them, or the test tests little.
  EXPECT_GE(with_checkpoint, kills / 2);
}

TEST(Kill, SigtermWritesItsCheckpointAtTheNextCheckAndDebrisIsIgnored) {
  TempDir dir("sigterm");
  const std::string case_file = write_case_and_reference(dir);
  const std::string run = dir.file("run");
  const pid_t pid = spawn_until_first_checkpoint(case_file, run);
  ASSERT_TRUE(std::filesystem::exists(run + "/checkpoint.bin"));
  const auto t0 = std::chrono::steady_clock::now();
  kill(pid, SIGTERM);
  const int code = wait_exit(pid);
  const double latency = seconds_since(t0);
  RecordProperty("sigterm_to_exit_seconds", std::to_string(latency));
  std::cout << "[sigterm] exit " << latency << " s after the signal\n";
  const std::string log = read_text(run + ".log");
  ASSERT_EQ(code, 75) << log;  // stopped, resumable
  // The signal lands inside a stage ("stopped on signal 15") or, when that stage reaches its end before the next
  // check, at the stage end ("stopped (signal 15) after a stage end"): both stop resumably at a checkpoint. The
  // second happened in a clean-clone CI run (session 15), where the test had accepted only the first.
  EXPECT_THAT(log, AnyOf(HasSubstr("stopped on signal 15"), HasSubstr("stopped (signal 15) after a stage end")));
  // The checkpoint is complete and lies on a check: a whole number of 200-step checks into its stage or
  // target.
  const Checkpoint c = read_checkpoint(run + "/checkpoint.bin");
  const long long origin = c.progress.target_step0 >= 0 && c.progress.stage == 1 ? c.progress.target_step0 : c.progress.stage_step0;
  EXPECT_EQ((c.progress.step - origin) % 200, 0) << c.progress.step << " " << origin;
  // Plant what a kill during the next checkpoint write would leave: a half-written temporary. The resume
  // must take the complete checkpoint, ignore the temporary and remove it.
  const std::string whole = read_text(run + "/checkpoint.bin");
  write_text(run + "/checkpoint.bin.tmp.99999", whole.substr(0, whole.size() / 2));
  ASSERT_EQ(run_cli("run '" + case_file + "' --resume '" + run + "' --threads 1 --backend cpu", run + ".resume.log"), 0);
  EXPECT_EQ(read_text(run + "/final_poses.csv"), read_text(dir.file("ref/final_poses.csv")));
  EXPECT_EQ(read_text(run + "/series.csv"), read_text(dir.file("ref/series.csv")));
  EXPECT_FALSE(has_temporaries(run));
}

// Two processes on one run directory would interleave their checkpoints and series rows: the second is
// refused naming the first's pid, and changes nothing; the lock (flock on RUN_DIR/run.lock) dies with its
// holder, so after a SIGKILL the run resumes at once.
TEST(Kill, ASecondProcessOnARunDirectoryIsRefusedAndTheLockDiesWithItsHolder) {
  TempDir dir("run_lock");
  const std::string case_file = write_case_and_reference(dir);
  const std::string run = dir.file("run");
  const pid_t pid = spawn_until_first_checkpoint(case_file, run);
  ASSERT_TRUE(std::filesystem::exists(run + "/checkpoint.bin"));
  ASSERT_EQ(kill(pid, SIGSTOP), 0);  // frozen while it holds the directory
  const std::string ck = read_text(run + "/checkpoint.bin"), series = read_text(run + "/series.csv");
  const std::string holder = "in use by another claydem process (pid " + std::to_string(pid) + ")";
  EXPECT_EQ(run_cli("run '" + case_file + "' --resume '" + run + "' --threads 1 --backend cpu", dir.file("second.log")), 1);
  EXPECT_THAT(read_text(dir.file("second.log")), AllOf(HasSubstr(holder), HasSubstr("Nothing was changed")));
  EXPECT_EQ(run_cli("run '" + case_file + "' --out '" + run + "' --threads 1 --backend cpu", dir.file("third.log")), 1);
  EXPECT_THAT(read_text(dir.file("third.log")), HasSubstr(holder));
  EXPECT_EQ(read_text(run + "/checkpoint.bin"), ck);
  EXPECT_EQ(read_text(run + "/series.csv"), series);
  kill(pid, SIGKILL);
  int sig = 0;
  wait_exit(pid, &sig);
  EXPECT_EQ(sig, SIGKILL);
  ASSERT_EQ(run_cli("run '" + case_file + "' --resume '" + run + "' --threads 1 --backend cpu", dir.file("resume.log")), 0)
      << read_text(dir.file("resume.log"));
  EXPECT_EQ(read_text(run + "/final_poses.csv"), read_text(dir.file("ref/final_poses.csv")));
}

// A full disk: the run directory on its own 4 MiB tmpfs, filled by another file once the run has written its
// first checkpoint, so the next write of the run (a series row or a checkpoint) finds no space. Needs the
// right to mount (root in a container that allows it); skipped otherwise.
TEST(Kill, FullDiskStopsTheRunClearlyAndKeepsThePreviousCheckpoint) {
  TempDir dir("fulldisk");
  const std::string case_file = dir.file("kill.toml");
  write_text(case_file, kill_case_text());
  const std::string mnt = dir.file("mnt");
  std::filesystem::create_directories(mnt);
  if (mount("tmpfs", mnt.c_str(), "tmpfs", 0, "size=4m") != 0) GTEST_SKIP() << "cannot mount a tmpfs here: " << std::strerror(errno);
  struct Unmount {
    std::string m;
    ~Unmount() { umount2(m.c_str(), MNT_DETACH); }
  } unmount{mnt};
  const std::string run = mnt + "/run";
  const pid_t pid = spawn_run(case_file, run);
  for (int i = 0; i < 1000 && !std::filesystem::exists(run + "/checkpoint.bin"); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_TRUE(std::filesystem::exists(run + "/checkpoint.bin"));
  {
    // Fill the file system.
    FILE* f = std::fopen((mnt + "/filler").c_str(), "wb");
    ASSERT_NE(f, nullptr);
    std::vector<char> block(4096, 'x');
    while (std::fwrite(block.data(), 1, block.size(), f) == block.size() && std::fflush(f) == 0) {
    }
    std::fclose(f);
  }
  const int rc = wait_exit(pid);
  const std::string log = read_text(run + ".log");
  const auto err = log.rfind("claydem: error");
  RecordProperty("message", err == std::string::npos ? log : log.substr(err));
  ASSERT_EQ(rc, 1) << log;
  EXPECT_THAT(log, AllOf(HasSubstr("claydem: error"), HasSubstr("No space left on device"), HasSubstr("--resume")));
  // The previous checkpoint is complete and the message names its step.
  const Checkpoint c = read_checkpoint(run + "/checkpoint.bin");
  EXPECT_THAT(log, HasSubstr("The last checkpoint, of step " + std::to_string(c.progress.step) + ", is intact"));
  // Room made, the run resumes and ends as an uninterrupted one.
  std::filesystem::remove(mnt + "/filler");
  ASSERT_EQ(run_cli("run '" + case_file + "' --resume '" + run + "' --threads 1 --backend cpu", dir.file("resume.log")), 0)
      << read_text(dir.file("resume.log"));
  ASSERT_EQ(run_cli("run '" + case_file + "' --out '" + dir.file("ref") + "' --threads 1 --backend cpu", dir.file("ref.log")), 0);
  EXPECT_EQ(read_text(run + "/final_poses.csv"), read_text(dir.file("ref/final_poses.csv")));
  EXPECT_EQ(read_text(run + "/series.csv"), read_text(dir.file("ref/series.csv")));
}

// SIGKILL exactly while a checkpoint is being written: the moment the k-th checkpoint's temporary is created,
// for k from the first to the last checkpoint of the run. The resume takes the previous complete checkpoint
// (none for k = 1: the resume is refused, nothing changed), removes the debris and ends bitwise identical to
// the uninterrupted run.
TEST(Kill, SigkillInsideCheckpointWritesResumesFromThePreviousOne) {
  TempDir dir("killwrite");
  const std::string case_file = dir.file("kill.toml");
  write_text(case_file, kill_case_text());
  bool killed = false;
  const int writes = watch_checkpoint_writes(case_file, dir.file("ref"), 0, &killed);
  ASSERT_GE(writes, 4) << "the run must write several checkpoints";
  const std::string ref_series = read_text(dir.file("ref/series.csv"));
  const std::string ref_final = read_text(dir.file("ref/final_poses.csv"));
  ASSERT_FALSE(ref_final.empty());
  const int points = std::min(writes, 8);
  int mid_write = 0;
  for (int i = 0; i < points; ++i) {
    const int k = 1 + static_cast<int>(std::lround(double(i) * (writes - 1) / (points - 1)));
    const std::string run = dir.file("run" + std::to_string(k));
    watch_checkpoint_writes(case_file, run, k, &killed);
    ASSERT_TRUE(killed) << "write " << k << " of " << writes;
    mid_write += has_temporaries(run) ? 1 : 0;
    const bool previous = std::filesystem::exists(run + "/checkpoint.bin");
    if (previous) {
      // The checkpoint on disk is complete (checksum) and is the one before the interrupted write at most.
      EXPECT_NO_THROW(read_checkpoint(run + "/checkpoint.bin")) << "write " << k;
    }
    const std::string log = run + ".resume.log";
    const int rc = run_cli("run '" + case_file + "' --resume '" + run + "' --threads 1 --backend cpu", log);
    if (!previous) {
      EXPECT_EQ(k, 1) << "only a kill during the first write leaves no checkpoint";
      EXPECT_NE(rc, 0);
      EXPECT_THAT(read_text(log), HasSubstr("no checkpoint to resume from"));
      continue;
    }
    ASSERT_EQ(rc, 0) << "write " << k << ":\n" << read_text(log);
    EXPECT_EQ(read_text(run + "/series.csv"), ref_series) << "write " << k;
    EXPECT_EQ(read_text(run + "/final_poses.csv"), ref_final) << "write " << k;
    EXPECT_FALSE(has_temporaries(run)) << "write " << k;
    std::filesystem::remove_all(run);
  }
  RecordProperty("checkpoint_writes", writes);
  RecordProperty("kill_points", points);
  RecordProperty("killed_with_the_temporary_on_disk", mid_write);
  std::cout << "[kill during writes] " << points << " kill points over " << writes << " checkpoint writes; "
            << mid_write << " left the temporary on disk (killed mid-write)\n";
  // The kill follows the temporary's creation by microseconds, the write with its fsync takes longer: most
  // kills must land inside the write, or the test would not test it.
  EXPECT_GE(mid_write, points / 2);
}

// An output that cannot be written at the start (a path through a regular file) is refused with the path and
// the reason, exit 1, and nothing is created.
TEST(Kill, UnwritableOutputIsRefusedWithThePathAndTheReason) {
  TempDir dir("unwritable");
  const std::string case_file = dir.file("kill.toml");
  write_text(case_file, kill_case_text());
  write_text(dir.file("a_file"), "x");
  const std::string out = dir.file("a_file") + "/run";
  const int rc = run_cli("run '" + case_file + "' --out '" + out + "' --threads 1 --backend cpu", dir.file("log"));
  const std::string log = read_text(dir.file("log"));
  EXPECT_EQ(rc, 1) << log;
  EXPECT_THAT(log, AllOf(HasSubstr("claydem: error"), HasSubstr(out), HasSubstr("Not a directory")));
  EXPECT_EQ(read_text(dir.file("a_file")), "x");
}

// docs/REPRODUCIBILITY.md: two runs of the same binary, backend (cpu) and thread count write the same final
// state bit for bit (final_poses.csv holds 17 significant digits) and the same series.
TEST(Reproducibility, SameBinaryBackendAndThreadsGiveIdenticalRuns) {
  TempDir dir("repro");
  const std::string case_file = dir.file("kill.toml");
  write_text(case_file, kill_case_text());
  for (const char* name : {"a", "b"})
    ASSERT_EQ(run_cli("run '" + case_file + "' --out '" + dir.file(name) + "' --threads 2 --backend cpu", dir.file("log")), 0)
        << read_text(dir.file("log"));
  EXPECT_EQ(read_text(dir.file("a/final_poses.csv")), read_text(dir.file("b/final_poses.csv")));
  EXPECT_EQ(read_text(dir.file("a/series.csv")), read_text(dir.file("b/series.csv")));
  EXPECT_FALSE(read_text(dir.file("a/final_poses.csv")).empty());
}

}  // namespace claydem::test
