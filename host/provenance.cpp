#include <omp.h>

#include <string>

#include "build_info.hpp"
#include "claydem/backend.hpp"
#ifdef CLAYDEM_HAVE_CUDA
#include "cuda_api.hpp"
#endif

namespace claydem {

std::string build_summary() {
  const BuildInfo& b = build_info();
  return std::string("claydem ") + b.version + " (commit " + b.commit + ", " + b.compiler + ", " + b.build_type +
         ", CUDA " + (b.cuda ? "on" : "off") + ")";
}

int resolved_threads(int asked) { return asked > 0 ? asked : omp_get_max_threads(); }

std::string run_provenance(const Backend& backend, int threads) {
  const std::string name = backend.name();
  std::string gpu = "none";
#ifdef CLAYDEM_HAVE_CUDA
  if (name.rfind("cuda", 0) == 0) gpu = cuda::device_name();
#endif
  return build_summary() + "; backend " + name + "; GPU " + gpu + "; threads " +
         std::to_string(resolved_threads(threads));
}

}  // namespace claydem
