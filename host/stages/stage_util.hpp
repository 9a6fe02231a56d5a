// Small helpers shared by the stage loops (host/stages/*_stage.cpp, run_stages.cpp).
#pragma once
#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>
#include <vector>

#include <fmt/format.h>

#include "claydem/system.hpp"

namespace claydem {

inline double wall_now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

// Steps in `interval` us at step dt (at least 1): every event of a stage falls on a multiple of one.
inline long long steps_for(double interval, double dt) { return std::max<long long>(1, std::llround(interval / dt)); }

// A wall-clock duration for the progress lines' ETAs.
inline std::string fmt_seconds(double s) {
  if (s < 120) return fmt::format("{:.0f} s", s);
  if (s < 7200) return fmt::format("{:.1f} min", s / 60);
  return fmt::format("{:.1f} h", s / 3600);
}

inline int wall_index(const std::vector<Wall>& walls, const std::string& name) {
  for (size_t i = 0; i < walls.size(); ++i)
    if (walls[i].name == name) return static_cast<int>(i);
  return -1;
}

}  // namespace claydem
