// The case's [backend] section as CudaOptions, and the CUDA factory the registry calls
// (host/backend_registry.cpp). Plain C++: compiled by the host compiler into the CUDA backend's library.
#include <cstdlib>
#include <initializer_list>
#include <stdexcept>
#include <string>

#include "cuda_api.hpp"

namespace claydem::cuda {

namespace {
std::string pick(const BackendOptions& o, const std::string& key, const std::string& fallback,
                 std::initializer_list<const char*> allowed) {
  const std::string v = o.mode("cuda", key, fallback);
  std::string list;
  for (const char* a : allowed) {
    if (v == a) return v;
    list += (list.empty() ? "" : ", ") + std::string(a);
  }
  throw std::invalid_argument("backend.cuda." + key + " must be one of " + list + ", got '" + v + "'");
}

// A two-valued environment variable: out = true for `yes`, false for `no`, unchanged when the variable is unset.
void env_choice(const char* var, const char* yes, const char* no, bool& out) {
  const char* p = std::getenv(var);
  if (!p) return;
  const std::string v = p;
  if (v == yes) out = true;
  else if (v == no) out = false;
  else throw std::invalid_argument(std::string(var) + " must be " + yes + " or " + no + ", got '" + v + "'");
}
// The three-valued keys, one mapping each for the case key and its environment variable (already checked against
// the allowed values).
void set_skin(const std::string& v, CudaOptions& c) {
  c.adaptive_skin = v != "case";
  c.skin_grows_on_rebuild_share = v == "adapt";
}
CudaOptions::PosePlace pose_place(const std::string& v) {
  return v == "rows" ? CudaOptions::PosePlace::Rows
         : v == "kernel" ? CudaOptions::PosePlace::Kernel : CudaOptions::PosePlace::Auto;
}
// An environment variable with one of `allowed`, or nullptr when unset.
const char* env_one_of(const char* var, std::initializer_list<const char*> allowed) {
  const char* p = std::getenv(var);
  if (!p) return nullptr;
  std::string list;
  for (const char* a : allowed) {
    if (std::string(p) == a) return p;
    list += (list.empty() ? "" : ", ") + std::string(a);
  }
  throw std::invalid_argument(std::string(var) + " must be one of " + list + ", got '" + p + "'");
}
}  // namespace

CudaOptions options_from(const BackendOptions& o) {
  CudaOptions c;
  c.precision = pick(o, "precision", "double", {"double", "mixed"}) == "mixed" ? Precision::Mixed : Precision::Double;
  c.reduction = pick(o, "reduction", "fixed", {"fixed", "atomic"}) == "atomic" ? Reduction::Atomic : Reduction::Fixed;
  c.rigid = pick(o, "path", "rigid", {"rigid", "sphere"}) == "rigid";
  c.prune = pick(o, "prune", "true", {"true", "false"}) == "true";
  const std::string rows = pick(o, "rows", "plain", {"plain", "prefetch", "entries"});
  c.rows_prefetch = rows == "prefetch";
  c.rows_entries = rows == "entries";
  set_skin(pick(o, "skin", "adapt", {"adapt", "cost", "case"}), c);
  c.skin_limit_factor = std::stod(pick(o, "skin_limit", "8", {"8", "16", "32"}));
  c.pair_skin_factor = std::stod(pick(o, "pair_skin", "1", {"1", "2", "4", "8"}));
  c.narrow_stash = pick(o, "narrow", "stash", {"stash", "search"}) == "stash";
  c.fused_step = pick(o, "step", "fused", {"fused", "split"}) == "fused";
  c.rows_by_count = pick(o, "row_order", "count", {"count", "a"}) == "count";
  c.partner_chunks = pick(o, "partners", "columns", {"columns", "chunks"}) == "chunks";
  c.overlap = pick(o, "overlap", "true", {"true", "false"}) == "true";
  c.walls_in_rows = pick(o, "walls", "rows", {"rows", "pose"}) == "rows";
  c.poses = pose_place(pick(o, "poses", "auto", {"auto", "kernel", "rows"}));
  c.scatter_in_finish = pick(o, "scatter", "finish", {"finish", "kernel"}) == "finish";
  if (o.law != "auto" && o.law != "general")
    throw std::invalid_argument("backend.law must be auto or general, got '" + o.law + "'");
  c.general_law = o.law == "general";
  return c;
}

// For bench/bench_gpu, which reads no case: the environment variables as CudaOptions. `claydem run` never calls
// this; it reads them once as overrides of the case's [backend] keys (host/case.cpp) and records them.
CudaOptions options_from_environment() {
  CudaOptions o;
  bool double_precision = o.precision == Precision::Double, fixed = o.reduction == Reduction::Fixed;
  env_choice("CLAYDEM_GPU_PRECISION", "double", "mixed", double_precision);
  env_choice("CLAYDEM_GPU_REDUCTION", "fixed", "atomic", fixed);
  o.precision = double_precision ? Precision::Double : Precision::Mixed;
  o.reduction = fixed ? Reduction::Fixed : Reduction::Atomic;
  env_choice("CLAYDEM_GPU_PATH", "rigid", "sphere", o.rigid);
  env_choice("CLAYDEM_GPU_PRUNE", "1", "0", o.prune);
  if (const char* q = std::getenv("CLAYDEM_GPU_ROWS")) {
    const std::string v = q;
    if (v == "prefetch") o.rows_prefetch = true, o.rows_entries = false;
    else if (v == "plain") o.rows_prefetch = false, o.rows_entries = false;
    else if (v == "entries") o.rows_prefetch = false, o.rows_entries = true;
    else throw std::invalid_argument("CLAYDEM_GPU_ROWS must be prefetch, plain or entries, got '" + v + "'");
  }
  if (const char* v = env_one_of("CLAYDEM_GPU_SKIN", {"adapt", "cost", "case"})) set_skin(v, o);
  if (const char* v = env_one_of("CLAYDEM_GPU_PAIR_SKIN", {"1", "2", "4", "8"})) o.pair_skin_factor = std::stod(v);
  if (const char* v = env_one_of("CLAYDEM_GPU_NARROW", {"stash", "search"})) o.narrow_stash = std::string(v) == "stash";
  env_choice("CLAYDEM_GPU_STEP", "fused", "split", o.fused_step);
  env_choice("CLAYDEM_GPU_ROW_ORDER", "count", "a", o.rows_by_count);
  env_choice("CLAYDEM_GPU_PARTNERS", "chunks", "columns", o.partner_chunks);
  env_choice("CLAYDEM_GPU_OVERLAP", "1", "0", o.overlap);
  env_choice("CLAYDEM_GPU_WALLS", "rows", "pose", o.walls_in_rows);
  if (const char* v = env_one_of("CLAYDEM_GPU_POSES", {"auto", "kernel", "rows"})) o.poses = pose_place(v);
  env_choice("CLAYDEM_GPU_SCATTER", "finish", "kernel", o.scatter_in_finish);
  if (const char* f = std::getenv("CLAYDEM_GPU_OVERLAP_WAVES")) {
    char* end = nullptr;
    const double v = std::strtod(f, &end);
    if (end == f || *end != '\0' || !(v >= 0))
      throw std::invalid_argument(std::string("CLAYDEM_GPU_OVERLAP_WAVES must be a number of waves >= 0, got '") + f +
                                  "'");
    o.overlap_rows_waves = v;
  }
  if (const char* f = std::getenv("CLAYDEM_GPU_INNER_SKIN")) {
    char* end = nullptr;
    const double v = std::strtod(f, &end);
    if (end == f || *end != '\0' || !(v > 0 && v <= 1))
      throw std::invalid_argument(std::string("CLAYDEM_GPU_INNER_SKIN must be a fraction of the skin in (0, 1], got '") +
                                  f + "'");
    o.rigid_inner_fraction = v;
  }
  return o;
}

}  // namespace claydem::cuda

namespace claydem {

std::unique_ptr<Backend> make_cuda_backend(const BackendOptions& options) {
  const cuda::CudaOptions o = cuda::options_from(options);  // bad values throw, with or without a device
  if (!cuda_backend_available()) return nullptr;
  return cuda::make_cuda_backend(o);
}

}  // namespace claydem
