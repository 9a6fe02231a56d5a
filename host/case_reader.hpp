// Strict, self-describing reading of TOML case files: every key is typed and range-checked, every unknown
// key is an error, and every message names the file, the key (dotted path) and the allowed range with its
// unit. Modules that add case sections (stages, calibration, analysis) read them through this class.
#pragma once
#include <optional>
#include <set>
#include <stdexcept>
#include <string>
#include <vector>

#include <toml++/toml.h>

namespace claydem {

class CaseError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class CaseReader {
 public:
  // `file` is only used in messages.
  CaseReader(const toml::table& root, std::string file) : root_(root), file_(std::move(file)) {}

  // A section; missing sections read as empty tables (their keys then take defaults or are reported
  // missing). `path` is dotted, e.g. "law.FF".
  const toml::table* section(const std::string& path) const;
  bool has(const std::string& path) const;

  double number(const std::string& path, std::optional<double> fallback, double lo, double hi,
                const std::string& unit, bool lo_open = false, bool hi_open = false) const;
  long long integer(const std::string& path, std::optional<long long> fallback, long long lo, long long hi) const;
  bool boolean(const std::string& path, std::optional<bool> fallback) const;
  std::string string(const std::string& path, std::optional<std::string> fallback,
                     const std::vector<std::string>& allowed = {}) const;
  std::vector<double> numbers(const std::string& path, size_t count_lo, size_t count_hi, double lo, double hi,
                              const std::string& unit) const;

  // Marks a key as known without reading it (for keys another module reads or that are read as a whole); its
  // value, if present, goes into resolved() as written.
  void accept(const std::string& path) const;
  // Every key read so far with the value it resolved to (the file's value or the default), as a table: the
  // case as understood. Keys absent from the file without a default (optional keys) are absent here too.
  const toml::table& resolved() const { return resolved_; }
  // Puts a value into resolved() at a dotted path (for values read by another reader, e.g. [[stages]]).
  void record(const std::string& path, toml::node&& value) const;
  // Throws CaseError listing every key of the file that nothing read.
  void reject_unknown() const;

  [[noreturn]] void fail(const std::string& path, const std::string& what) const;
  const std::string& file() const { return file_; }
  const toml::table& root() const { return root_; }

 private:
  const toml::node* find(const std::string& path) const;
  const toml::table& root_;
  std::string file_;
  mutable std::set<std::string> seen_;
  mutable toml::table resolved_;
};

// Formats a number the way a user would write it.
std::string fmt_num(double v);

}  // namespace claydem
