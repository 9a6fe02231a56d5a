// Built only when claydem is configured without CUDA: the CUDA backend factory reports that it is absent.
#include "claydem/backend.hpp"

namespace claydem {
std::unique_ptr<Backend> make_cuda_backend() { return nullptr; }
std::unique_ptr<Backend> make_cuda_backend(const BackendOptions&) { return nullptr; }
bool cuda_backend_available() { return false; }
}  // namespace claydem
