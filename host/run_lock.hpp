// One process per run directory. Two `claydem run` processes on one directory (a study script and a manual
// resume, say) would interleave their checkpoints and series rows; the second is refused instead. The lock is
// an flock(2) on RUN_DIR/run.lock, so the kernel drops it when its holder exits, even by SIGKILL: a killed run
// never leaves a stale lock behind.
#pragma once

#include <string>

namespace claydem {

class RunDirLock {
 public:
  // Creates RUN_DIR/run.lock if needed and takes it, or throws naming the holder's pid; changes nothing else.
  explicit RunDirLock(const std::string& run_dir);
  ~RunDirLock();
  RunDirLock(const RunDirLock&) = delete;
  RunDirLock& operator=(const RunDirLock&) = delete;

 private:
  int fd_ = -1;
};

}  // namespace claydem
