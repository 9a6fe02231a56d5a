// The backends this claydem knows: name -> factory, what each supports (its modes, as the case keys
// backend.<name>.<key> that host/case.cpp reads), and whether it is compiled in and has a device. `--backend`
// takes its allowed names from here, and the backend tests (tests/backend_params.hpp) run once per registered
// backend and mode. A new backend adds one entry in host/backend_registry.cpp.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "claydem/backend.hpp"

namespace claydem {

// One mode of a backend: read from the case as backend.<backend>.<key>; `allowed.front()` is the default. A
// boolean mode has allowed = {"true", "false"} (or the reverse) and is written in TOML as a boolean.
struct BackendMode {
  std::string key;
  std::vector<std::string> allowed;
  std::string doc;  // one line, for cases/README.md and messages
  bool boolean = false;
};

struct BackendEntry {
  std::string name;                 // "cpu", "cuda"
  std::string summary;              // one line
  std::vector<BackendMode> modes;   // e.g. cuda: precision, reduction, path, prune
  bool built = false;               // compiled into this claydem
  bool (*available)() = nullptr;    // built, and a device is present
  std::unique_ptr<Backend> (*make)(const BackendOptions&) = nullptr;
  const BackendMode* mode(const std::string& key) const {
    for (const auto& m : modes)
      if (m.key == key) return &m;
    return nullptr;
  }
  // The allowed values of a mode (empty when the backend has no such mode): e.g. allowed("precision").
  std::vector<std::string> allowed(const std::string& key) const {
    const BackendMode* m = mode(key);
    return m ? m->allowed : std::vector<std::string>{};
  }
};

const std::vector<BackendEntry>& backend_registry();
const BackendEntry* find_backend(const std::string& name);  // null when not registered
// "auto" followed by every registered name: the allowed values of backend.name and --backend.
std::vector<std::string> backend_names();
std::string backend_name_list();  // the same, comma separated, for messages
// The modes backend.law may take (common to every backend).
const std::vector<std::string>& law_choices();

// Resolves options.name ("auto": the first registered backend other than cpu that is available, else cpu) and
// calls its factory. Throws std::runtime_error naming backend.name when the backend is not built or has no
// device, and std::invalid_argument naming the key for a mode value the backend does not support.
std::unique_ptr<Backend> make_backend(const BackendOptions& options);
// The name make_backend() picks for these options (for messages; does not create a backend).
std::string resolve_backend_name(const BackendOptions& options);

}  // namespace claydem
