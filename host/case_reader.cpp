#include "case_reader.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace claydem {

std::string fmt_num(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

const toml::node* CaseReader::find(const std::string& path) const {
  const toml::node* n = &root_;
  size_t start = 0;
  while (n) {
    const size_t dot = path.find('.', start);
    const std::string part = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    const toml::table* t = n->as_table();
    if (!t) return nullptr;
    n = t->get(part);
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  return n;
}

const toml::table* CaseReader::section(const std::string& path) const {
  seen_.insert(path);
  const toml::node* n = find(path);
  if (!n) return nullptr;
  if (!n->is_table()) fail(path, "must be a table ([" + path + "])");
  return n->as_table();
}

void CaseReader::record(const std::string& path, toml::node&& value) const {
  toml::table* t = &resolved_;
  size_t start = 0;
  for (size_t dot; (dot = path.find('.', start)) != std::string::npos; start = dot + 1) {
    const std::string part = path.substr(start, dot - start);
    if (!t->contains(part) || !(*t)[part].is_table()) t->insert_or_assign(part, toml::table{});
    t = (*t)[part].as_table();
  }
  t->insert_or_assign(path.substr(start), std::move(value));
}

void CaseReader::accept(const std::string& path) const {
  seen_.insert(path);
  if (const toml::node* n = find(path)) {
    n->visit([&](const auto& v) {
      auto copy = v;
      record(path, std::move(copy));
    });
  }
}

bool CaseReader::has(const std::string& path) const { return find(path) != nullptr; }

void CaseReader::fail(const std::string& path, const std::string& what) const {
  throw CaseError(file_ + ": " + path + ": " + what);
}

double CaseReader::number(const std::string& path, std::optional<double> fallback, double lo, double hi,
                          const std::string& unit, bool lo_open, bool hi_open) const {
  seen_.insert(path);
  const toml::node* n = find(path);
  const std::string range = std::string(lo_open ? "(" : "[") + fmt_num(lo) + ", " + fmt_num(hi) +
                            (hi_open ? ")" : "]") + (unit.empty() ? "" : " " + unit);
  if (!n) {
    if (fallback) {
      record(path, toml::value<double>(*fallback));
      return *fallback;
    }
    fail(path, "missing; give a number in " + range);
  }
  double v;
  if (auto d = n->value<double>(); d && (n->is_floating_point() || n->is_integer())) {
    v = *d;
  } else {
    fail(path, "must be a number in " + range + ", got a " + std::string(toml::impl::node_type_friendly_names[static_cast<int>(n->type())]));
  }
  if (!std::isfinite(v) || v < lo || v > hi || (lo_open && v == lo) || (hi_open && v == hi))
    fail(path, "= " + fmt_num(v) + " is outside the allowed range " + range);
  record(path, toml::value<double>(v));
  return v;
}

long long CaseReader::integer(const std::string& path, std::optional<long long> fallback, long long lo,
                              long long hi) const {
  seen_.insert(path);
  const toml::node* n = find(path);
  const std::string range = "[" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  if (!n) {
    if (fallback) {
      record(path, toml::value<int64_t>(*fallback));
      return *fallback;
    }
    fail(path, "missing; give an integer in " + range);
  }
  if (!n->is_integer()) fail(path, "must be an integer in " + range);
  const long long v = *n->value<long long>();
  if (v < lo || v > hi) fail(path, "= " + std::to_string(v) + " is outside the allowed range " + range);
  record(path, toml::value<int64_t>(v));
  return v;
}

bool CaseReader::boolean(const std::string& path, std::optional<bool> fallback) const {
  seen_.insert(path);
  const toml::node* n = find(path);
  if (!n) {
    if (fallback) {
      record(path, toml::value<bool>(*fallback));
      return *fallback;
    }
    fail(path, "missing; give true or false");
  }
  if (!n->is_boolean()) fail(path, "must be true or false");
  record(path, toml::value<bool>(*n->value<bool>()));
  return *n->value<bool>();
}

std::string CaseReader::string(const std::string& path, std::optional<std::string> fallback,
                               const std::vector<std::string>& allowed) const {
  seen_.insert(path);
  const toml::node* n = find(path);
  std::string choices;
  for (size_t i = 0; i < allowed.size(); ++i) choices += (i ? ", \"" : "\"") + allowed[i] + "\"";
  if (!n) {
    if (fallback) {
      // A default outside the allowed values means "not given" (e.g. no speed preset): nothing to record, so
      // the resolved case reads back as itself.
      if (allowed.empty() || std::find(allowed.begin(), allowed.end(), *fallback) != allowed.end())
        record(path, toml::value<std::string>(*fallback));
      return *fallback;
    }
    fail(path, allowed.empty() ? "missing; give a string" : "missing; give one of " + choices);
  }
  if (!n->is_string()) fail(path, allowed.empty() ? "must be a string" : "must be one of " + choices);
  std::string v = *n->value<std::string>();
  if (!allowed.empty()) {
    bool ok = false;
    for (const auto& a : allowed) ok |= (a == v);
    if (!ok) fail(path, "= \"" + v + "\" is not one of " + choices);
  }
  record(path, toml::value<std::string>(v));
  return v;
}

std::vector<double> CaseReader::numbers(const std::string& path, size_t count_lo, size_t count_hi, double lo,
                                        double hi, const std::string& unit) const {
  seen_.insert(path);
  const toml::node* n = find(path);
  const std::string range = "[" + fmt_num(lo) + ", " + fmt_num(hi) + "]" + (unit.empty() ? "" : " " + unit);
  if (!n) fail(path, "missing; give an array of numbers in " + range);
  const toml::array* a = n->as_array();
  if (!a) fail(path, "must be an array of numbers in " + range);
  if (a->size() < count_lo || a->size() > count_hi)
    fail(path, "must have between " + std::to_string(count_lo) + " and " + std::to_string(count_hi) +
                   " entries, has " + std::to_string(a->size()));
  std::vector<double> out;
  for (size_t i = 0; i < a->size(); ++i) {
    auto d = (*a)[i].value<double>();
    if (!d) fail(path + "[" + std::to_string(i) + "]", "must be a number in " + range);
    if (!std::isfinite(*d) || *d < lo || *d > hi)
      fail(path + "[" + std::to_string(i) + "]", "= " + fmt_num(*d) + " is outside the allowed range " + range);
    out.push_back(*d);
  }
  toml::array rec;
  for (double d : out) rec.push_back(d);
  record(path, std::move(rec));
  return out;
}

static void collect_keys(const toml::table& t, const std::string& prefix, std::vector<std::string>& out) {
  for (const auto& [k, v] : t) {
    const std::string path = prefix.empty() ? std::string(k.str()) : prefix + "." + std::string(k.str());
    if (const toml::table* sub = v.as_table()) {
      collect_keys(*sub, path, out);
      if (sub->empty()) out.push_back(path);
    } else {
      out.push_back(path);
    }
  }
}

void CaseReader::reject_unknown() const {
  std::vector<std::string> keys;
  collect_keys(root_, "", keys);
  std::string bad;
  for (const auto& k : keys) {
    // A key is known if it or any enclosing section was marked as read by its owner as a whole.
    bool known = seen_.count(k) > 0;
    for (size_t dot = k.rfind('.'); !known && dot != std::string::npos; dot = k.rfind('.', dot - 1)) {
      if (seen_.count(k.substr(0, dot) + ".*")) known = true;
      if (dot == 0) break;
    }
    if (!known) bad += (bad.empty() ? "" : ", ") + k;
  }
  if (!bad.empty()) throw CaseError(file_ + ": unknown key(s): " + bad + " (see cases/README.md for the keys)");
}

}  // namespace claydem
