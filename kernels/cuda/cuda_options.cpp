// The case's [backend] section as CudaOptions, and the CUDA factory the registry calls
// (host/backend_registry.cpp). Plain C++: compiled by the host compiler into the CUDA backend's library.
#include <stdexcept>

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
  c.rigid = pick(o, "path", "sphere", {"sphere", "rigid"}) == "rigid";
  c.prune = pick(o, "prune", "true", {"true", "false"}) == "true";
  c.rows_prefetch = pick(o, "rows", "plain", {"plain", "prefetch"}) == "prefetch";
  if (o.law != "auto" && o.law != "general")
    throw std::invalid_argument("backend.law must be auto or general, got '" + o.law + "'");
  c.general_law = o.law == "general";
  return c;
}

}  // namespace claydem::cuda

namespace claydem {

std::unique_ptr<Backend> make_cuda_backend(const BackendOptions& options) {
  const cuda::CudaOptions o = cuda::options_from(options);  // bad values throw, with or without a device
  if (!cuda_backend_available()) return nullptr;
  return cuda::make_cuda_backend(o);
}

}  // namespace claydem
