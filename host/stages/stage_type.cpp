// The stage-type registry (host/stages/stage_type.hpp).
//
// The built-in types are named here, not registered by a static object in their own files: the core is a
// static library, and the linker drops an object file nothing refers to, so a self-registering stage file
// would silently vanish from the binary. The list's order is the order the case reader's allowed values
// name them in, and the order of the types' run-wide lines in fidelity.txt.
#include "stages/stage_type.hpp"

#include <algorithm>
#include <stdexcept>

namespace claydem {

// Each defined in its own file: host/stages/<type>_stage.cpp.
const StageType& settle_stage_type();
const StageType& compress_stage_type();

namespace {

struct Registry {
  std::vector<const StageType*> builtin;
  std::vector<std::unique_ptr<StageType>> added;  // StageTypeRegistration, in registration order
};

Registry& registry() {
  static Registry r{{&settle_stage_type(), &compress_stage_type()}, {}};
  return r;
}

const StageType* find(const std::string& name) {
  const Registry& r = registry();
  for (const StageType* t : r.builtin)
    if (t->name() == name) return t;
  for (const auto& t : r.added)
    if (t->name() == name) return t.get();
  return nullptr;
}

}  // namespace

std::vector<std::string> stage_type_names() {
  const Registry& r = registry();
  std::vector<std::string> names;
  for (const StageType* t : r.builtin) names.push_back(t->name());
  for (const auto& t : r.added) names.push_back(t->name());
  return names;
}

const StageType& stage_type(const std::string& name) {
  if (const StageType* t = find(name)) return *t;
  std::string list;
  for (const auto& n : stage_type_names()) list += (list.empty() ? "" : ", ") + n;
  throw std::invalid_argument("unknown stage type \"" + name + "\" (registered: " + list + ")");
}

StageTypeRegistration::StageTypeRegistration(std::unique_ptr<StageType> type) : name_(type->name()) {
  if (find(name_)) throw std::invalid_argument("stage type \"" + name_ + "\" is registered already");
  registry().added.push_back(std::move(type));
}

StageTypeRegistration::~StageTypeRegistration() {
  auto& added = registry().added;
  added.erase(std::remove_if(added.begin(), added.end(), [&](const auto& t) { return t->name() == name_; }),
              added.end());
}

// The default result measures: a stage as a whole.
void StageType::complete_result(StageContext& ctx, StageResult& res, const StepReport& r, const PlateletState& s) const {
  res.wall_seconds = ctx.run_progress().stage_wall;
  res.sigma_top = ctx.sigma_top(r);
  res.void_ratio = ctx.void_ratio(ctx.sediment_height(s));
}

}  // namespace claydem
