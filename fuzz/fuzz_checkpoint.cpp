// libFuzzer target: the checkpoint decoder. First byte even: the input is decoded as a whole file (header,
// checksum). Odd: the rest is taken as a payload and wrapped in a valid header and checksum, so the fuzzer
// reaches the record parser behind the checksum. Refusals are CheckpointError; any other exception, a crash,
// a sanitizer report or an allocation beyond the input's size is a finding. A decoded checkpoint of the current
// format version must encode back to the same bytes (an older version is written anew as the current one).
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>

#include "checkpoint.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  std::string bytes(reinterpret_cast<const char*>(data + 1), size - 1);
  if (data[0] & 1) {
    const std::uint32_t version = claydem::kCheckpointFormatVersion;
    const std::uint64_t n = bytes.size();
    const std::uint64_t sum = claydem::fnv1a64(bytes.data(), bytes.size());
    std::string file = "CLAYCKP1";
    file.append(reinterpret_cast<const char*>(&version), sizeof(version));
    file.append(reinterpret_cast<const char*>(&n), sizeof(n));
    file += bytes;
    file.append(reinterpret_cast<const char*>(&sum), sizeof(sum));
    bytes = file;
  }
  try {
    const claydem::Checkpoint c = claydem::decode_checkpoint(bytes, "<fuzz>");
    std::uint32_t version = 0;
    std::memcpy(&version, bytes.data() + 8, sizeof(version));  // decoded, so the header is there
    if (version == claydem::kCheckpointFormatVersion && claydem::encode_checkpoint(c) != bytes) std::abort();
  } catch (const claydem::CheckpointError&) {
  }
  return 0;
}
