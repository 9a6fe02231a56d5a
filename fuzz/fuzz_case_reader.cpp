// libFuzzer target: the TOML case reader. Any input must either parse to a case or be refused with a
// CaseError (file, key, allowed range); any other exception, a crash or a sanitizer report is a finding.
#include <cstddef>
#include <cstdint>
#include <string>

#include "case.hpp"
#include "case_reader.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  try {
    claydem::read_case_string(text, "<fuzz>");
  } catch (const claydem::CaseError&) {
  }
  return 0;
}
