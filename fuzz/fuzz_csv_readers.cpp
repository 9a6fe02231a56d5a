// libFuzzer target: the poses and template CSV readers (they read paths, so the input goes through a file
// in /dev/shm). The first byte picks the reader. Refusals are std::runtime_error naming file and line; any
// other exception, a crash or a sanitizer report is a finding. Accepted poses must be finite with unit
// quaternions and distinct ids, accepted templates finite with positive radii.
#include <unistd.h>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <set>
#include <string>

#include "config_io.hpp"

namespace {
const std::string& scratch() {
  static const std::string p = "/dev/shm/claydem_fuzz_csv_" + std::to_string(::getpid()) + ".csv";
  return p;
}
bool finite(claydem::Vec3 v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  {
    std::ofstream out(scratch(), std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data + 1), static_cast<std::streamsize>(size - 1));
  }
  try {
    if (data[0] & 1) {
      const claydem::PosesFile f = claydem::read_poses_csv(scratch());
      std::set<int> ids;
      for (int i = 0; i < f.state.count(); ++i) {
        const auto& q = f.state.quat[i];
        const double n = std::sqrt(q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z);
        if (!finite(f.state.pos[i]) || !(std::fabs(n - 1) < 1e-9) || !ids.insert(f.state.id[i]).second) std::abort();
      }
    } else {
      const claydem::PlateletTemplate t = claydem::read_template_csv(scratch());
      for (int i = 0; i < t.count(); ++i)
        if (!finite(t.offset[i]) || !(t.radius[i] > 0) || !std::isfinite(t.radius[i])) std::abort();
    }
  } catch (const std::runtime_error&) {
  }
  return 0;
}
