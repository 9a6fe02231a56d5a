// Regression tests for what fuzz/ found in the checkpoint reader: a damaged count behind a valid checksum made
// it allocate up to 1e6 stage results (~100 MB) from a 4 KB file; a wall type outside the enum was accepted.
// Both are refused now, naming the file.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstring>

#include "checkpoint.hpp"

using ::testing::HasSubstr;
using namespace claydem;

namespace {

// Re-seals a checkpoint whose payload was edited: the checksum is the last 8 bytes, over the payload that
// follows the 20-byte header.
std::string reseal(std::string b) {
  const size_t head = 8 + 4 + 8;
  const std::uint64_t sum = fnv1a64(b.data() + head, b.size() - head - 8);
  std::memcpy(&b[b.size() - 8], &sum, 8);
  return b;
}

std::string decode_error(const std::string& bytes) {
  try {
    decode_checkpoint(bytes, "ck.bin");
  } catch (const CheckpointError& e) {
    return e.what();
  }
  return "(accepted)";
}

}  // namespace

TEST(FuzzRegressions, CheckpointCountsAreBoundedByTheBytesLeft) {
  Checkpoint a;
  a.state.add({0, 0, 1}, Quat{1, 0, 0, 0});
  Checkpoint b = a;
  b.progress.results.push_back(StageResult{});
  const std::string ea = encode_checkpoint(a), eb = encode_checkpoint(b);
  size_t at = 8 + 4 + 8;  // the stage-result count: the first payload byte where the two encodings differ
  while (at < ea.size() && ea[at] == eb[at]) ++at;
  ASSERT_LT(at + 8, ea.size());
  std::string bad = ea;
  const std::uint64_t huge = 1000000;  // accepted before (the old limit), though the file holds no such records
  std::memcpy(&bad[at], &huge, 8);
  EXPECT_THAT(decode_error(reseal(bad)), HasSubstr("stage result count"));
  EXPECT_EQ(decode_error(ea), "(accepted)");
}

TEST(FuzzRegressions, CheckpointWallTypeOutsideTheEnumIsRefused) {
  Checkpoint c;
  c.state.add({0, 0, 1}, Quat{1, 0, 0, 0});
  Wall w;
  w.name = "bottom";
  c.walls.push_back(w);
  EXPECT_EQ(decode_error(encode_checkpoint(c)), "(accepted)");
  c.walls[0].type = static_cast<WallType>(7);
  EXPECT_THAT(decode_error(encode_checkpoint(c)), HasSubstr("wall type"));
}
