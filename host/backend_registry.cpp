// The backend registry (include/claydem/backend_registry.hpp). Every backend is listed whether or not it is
// compiled in, so a case names the same keys on every build; one that is not built fails at make_backend().
#include "claydem/backend_registry.hpp"

#include <algorithm>
#include <stdexcept>

namespace claydem {

namespace {

bool always() { return true; }

#ifdef CLAYDEM_HAVE_CUDA
constexpr bool kCudaBuilt = true;
#else
constexpr bool kCudaBuilt = false;
#endif

std::unique_ptr<Backend> make_cpu(const BackendOptions& o) { return make_cpu_backend(o); }
std::unique_ptr<Backend> make_cuda(const BackendOptions& o) { return make_cuda_backend(o); }

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (size_t i = 0; i < v.size(); ++i) s += (i ? ", " : "") + v[i];
  return s;
}

}  // namespace

const std::vector<BackendEntry>& backend_registry() {
  static const std::vector<BackendEntry> registry = {
      {"cpu",
       "OpenMP CPU backend (kernels/cpu): platelet-pair lists evaluated from relative poses, double precision, "
       "per-thread sums in thread order",
       {{"simd", {"auto", "avx2", "none"},
         "widest vector kernel the pair loop may use: auto (AVX-512 or AVX2 where the CPU has them), avx2, none "
         "(baseline x86-64); a cap, the CPU's own support still decides"},
        {"prune", {"true", "false"}, "per-pair pruned (two-level) lists in the pair loop", true}},
       true, &always, &make_cpu},
      {"cuda",
       "CUDA backend (kernels/cuda)",
       {{"precision", {"double", "mixed"}, "double, or mixed (float distance and law on relative vectors formed in double)"},
        {"reduction", {"fixed", "atomic"},
         "fixed (64-bit fixed-point integer sums: bitwise reproducible) or atomic (double atomics)"},
        {"path", {"rigid", "sphere"},
         "rigid (template pairs per platelet pair, CUDA graphs; double precision only: mixed runs the sphere path) "
         "or sphere (per-sphere world positions, sorted sphere list)"},
        {"prune", {"true", "false"},
         "two-level lists: the sphere path's force kernel, and the rigid path's rows kernel, read the pairs within "
         "cutoff + a fraction of the skin, re-pruned as the motion requires (fixed mode: bitwise the same forces)",
         true},
        {"rows", {"plain", "prefetch", "entries"},
         "rigid path: the rows kernel's partner loop, plain or prefetching the next partner's record (same sums), "
         "or entries (one thread per template pair; fixed mode rounds per pair)"},
        {"skin", {"adapt", "cost", "case"},
         "rigid path: the list skin follows the measured cost per step and grows after a list whose rebuild took "
         "over a quarter of its time (adapt), follows the cost alone (cost: session 20's rule), or stays "
         "neighbours.skin (case); forces do not depend on it"},
        {"skin_limit", {"8", "16", "32"},
         "rigid path: the adapted skin's upper limit, as a multiple of neighbours.skin; forces do not depend on it"},
        {"pair_skin", {"1", "2", "4", "8"},
         "rigid path: the platelet-pair list's and wall items' skin as a multiple of the rows' skin (a wider pair list "
         "outlasts platelets moving together; measured no faster in reduced B's settle, session 24); forces do not "
         "depend on it"},
        {"narrow", {"stash", "search"},
         "rigid path: a rebuild's narrow phase fills the rows from those its count pass kept (stash) or searches "
         "again (search: two passes); the same rows in the same places"},
        {"step", {"fused", "split"},
         "rigid path: a step as two to four kernels (fused: poses, rows with the walls, scatter, finish with the next kick + "
         "drift) or six (split); bitwise the same trajectory in fixed mode"},
        {"row_order", {"count", "a"},
         "rigid path: each pair's rows by descending partner count (count: a warp's rows of like length) or in "
         "ascending sphere a; bitwise the same forces in fixed mode"},
        {"partners", {"columns", "chunks"},
         "rigid path, pruned rows: partners column-major (columns) or eight to a 16-byte chunk (chunks: one load a "
         "row; measured no faster, H100, session 19); bitwise the same forces in fixed mode"},
        {"overlap", {"true", "false"},
         "rigid path, fused step: each kernel launched while the one before runs and waiting on the device for its "
         "results (programmatic dependent launch, sm_90+); bitwise the same trajectory in fixed mode",
         true},
        {"walls", {"rows", "pose"},
         "rigid path, fused step: the wall items as blocks of the rows kernel, beside the rows (rows), or of the "
         "pose kernel, before them (pose); bitwise the same trajectory in fixed mode"},
        {"poses", {"auto", "kernel", "rows"},
         "rigid path, fused step with walls = rows: the pairs' relative poses from a pose kernel (kernel) or formed "
         "by each row in the rows kernel, the pose kernel gone (rows: three kernels a step); auto: rows while the "
         "rows grid is at most 4 waves (a reduced sample), kernel above (dense); bitwise the same trajectory in "
         "fixed mode"},
        {"scatter", {"finish", "kernel"},
         "rigid path, fused step: the pair sums gathered by each platelet's warp in the finish kernel (finish: no "
         "scatter kernel) or added to both platelets with atomics by a scatter kernel (kernel); bitwise the same "
         "trajectory in fixed mode"}},
       kCudaBuilt, &cuda_backend_available, &make_cuda},
  };
  return registry;
}

const BackendEntry* find_backend(const std::string& name) {
  for (const auto& e : backend_registry())
    if (e.name == name) return &e;
  return nullptr;
}

std::vector<std::string> backend_names() {
  std::vector<std::string> n{"auto"};
  for (const auto& e : backend_registry()) n.push_back(e.name);
  return n;
}

std::string backend_name_list() { return join(backend_names()); }

const std::vector<std::string>& law_choices() {
  static const std::vector<std::string> c{"auto", "general"};
  return c;
}

std::string resolve_backend_name(const BackendOptions& o) {
  if (o.name != "auto") return o.name;
  // A GPU when this build has one and a device is visible (its tests passed on H100, bench/NOTES.md), else the CPU.
  for (const auto& e : backend_registry())
    if (e.name != "cpu" && e.built && e.available()) return e.name;
  return "cpu";
}

std::unique_ptr<Backend> make_backend(const BackendOptions& o) {
  const std::string name = resolve_backend_name(o);
  const BackendEntry* e = find_backend(name);
  if (!e) throw std::runtime_error("backend.name (or --backend) must be one of " + join(backend_names()) + ", got '" + name + "'");
  if (std::find(law_choices().begin(), law_choices().end(), o.law) == law_choices().end())
    throw std::invalid_argument("backend.law must be one of " + join(law_choices()) + ", got '" + o.law + "'");
  for (const auto& m : e->modes) {
    const std::string v = o.mode(e->name, m.key, m.allowed.front());
    if (std::find(m.allowed.begin(), m.allowed.end(), v) == m.allowed.end())
      throw std::invalid_argument("backend." + e->name + "." + m.key + " must be one of " + join(m.allowed) + ", got '" + v + "'");
  }
  if (!e->built)
    throw std::runtime_error("backend.name = " + name + " (or --backend " + name + "): this claydem was built without the " +
                             name + " backend");
  std::unique_ptr<Backend> b = e->available() ? e->make(o) : nullptr;
  if (!b) throw std::runtime_error("backend.name = " + name + " (or --backend " + name + "): no device is visible");
  return b;
}

}  // namespace claydem
