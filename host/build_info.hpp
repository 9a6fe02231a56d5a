// What produced a run: the build (version, git commit, compiler, build type, CUDA) and, at run time, the
// backend with its modes, the GPU and the thread count. Written into `claydem --version`, the run's first
// output lines, run.log, case.resolved.toml and the headers of series.csv, stages.csv and fidelity.txt.
#pragma once
#include <string>

namespace claydem {

class Backend;

struct BuildInfo {
  const char* version;     // project version (CMakeLists.txt)
  const char* commit;      // `git describe --always --dirty` at build time; "unknown" outside git
  const char* compiler;    // e.g. "GNU 12.2.0"
  const char* build_type;  // CMAKE_BUILD_TYPE
  bool cuda;               // built with the CUDA backend
};
const BuildInfo& build_info();

// "claydem 0.1.0 (commit 756deec-dirty, GNU 12.2.0, Release, CUDA on)"
std::string build_summary();

// The run's provenance, one line: build summary; backend name with its modes; GPU name (or "none");
// threads. `threads` is the thread count asked for (0: OpenMP's default, which is resolved here).
std::string run_provenance(const Backend& backend, int threads);
// The thread count a run with --threads `asked` uses (0: OpenMP's default).
int resolved_threads(int asked);

}  // namespace claydem
