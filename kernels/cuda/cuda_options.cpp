// The case's [backend] section as CudaOptions, and the CUDA factory the registry calls
// (host/backend_registry.cpp). Plain C++: compiled by the host compiler into the CUDA backend's library.
#include <cstdlib>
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
  c.adaptive_skin = pick(o, "skin", "adapt", {"adapt", "case"}) == "adapt";
  c.fused_step = pick(o, "step", "fused", {"fused", "split"}) == "fused";
  c.rows_by_count = pick(o, "row_order", "count", {"count", "a"}) == "count";
  if (o.law != "auto" && o.law != "general")
    throw std::invalid_argument("backend.law must be auto or general, got '" + o.law + "'");
  c.general_law = o.law == "general";
  return c;
}

// For bench/bench_gpu, which reads no case: the environment variables as CudaOptions. `claydem run` never calls
// this; it reads them once as overrides of the case's [backend] keys (host/case.cpp) and records them.
CudaOptions options_from_environment() {
  CudaOptions o;
  if (const char* p = std::getenv("CLAYDEM_GPU_PRECISION")) {
    const std::string v = p;
    if (v == "double") o.precision = Precision::Double;
    else if (v == "mixed") o.precision = Precision::Mixed;
    else throw std::invalid_argument("CLAYDEM_GPU_PRECISION must be double or mixed, got '" + v + "'");
  }
  if (const char* r = std::getenv("CLAYDEM_GPU_REDUCTION")) {
    const std::string v = r;
    if (v == "fixed") o.reduction = Reduction::Fixed;
    else if (v == "atomic") o.reduction = Reduction::Atomic;
    else throw std::invalid_argument("CLAYDEM_GPU_REDUCTION must be fixed or atomic, got '" + v + "'");
  }
  if (const char* q = std::getenv("CLAYDEM_GPU_PATH")) {
    const std::string v = q;
    if (v == "rigid") o.rigid = true;
    else if (v == "sphere") o.rigid = false;
    else throw std::invalid_argument("CLAYDEM_GPU_PATH must be rigid or sphere, got '" + v + "'");
  }
  if (const char* q = std::getenv("CLAYDEM_GPU_PRUNE")) {
    const std::string v = q;
    if (v == "1") o.prune = true;
    else if (v == "0") o.prune = false;
    else throw std::invalid_argument("CLAYDEM_GPU_PRUNE must be 1 or 0, got '" + v + "'");
  }
  if (const char* q = std::getenv("CLAYDEM_GPU_ROWS")) {
    const std::string v = q;
    if (v == "prefetch") o.rows_prefetch = true, o.rows_entries = false;
    else if (v == "plain") o.rows_prefetch = false, o.rows_entries = false;
    else if (v == "entries") o.rows_prefetch = false, o.rows_entries = true;
    else throw std::invalid_argument("CLAYDEM_GPU_ROWS must be prefetch, plain or entries, got '" + v + "'");
  }
  if (const char* q = std::getenv("CLAYDEM_GPU_SKIN")) {
    const std::string v = q;
    if (v == "adapt") o.adaptive_skin = true;
    else if (v == "case") o.adaptive_skin = false;
    else throw std::invalid_argument("CLAYDEM_GPU_SKIN must be adapt or case, got '" + v + "'");
  }
  if (const char* q = std::getenv("CLAYDEM_GPU_STEP")) {
    const std::string v = q;
    if (v == "fused") o.fused_step = true;
    else if (v == "split") o.fused_step = false;
    else throw std::invalid_argument("CLAYDEM_GPU_STEP must be fused or split, got '" + v + "'");
  }
  if (const char* q = std::getenv("CLAYDEM_GPU_ROW_ORDER")) {
    const std::string v = q;
    if (v == "count") o.rows_by_count = true;
    else if (v == "a") o.rows_by_count = false;
    else throw std::invalid_argument("CLAYDEM_GPU_ROW_ORDER must be count or a, got '" + v + "'");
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
