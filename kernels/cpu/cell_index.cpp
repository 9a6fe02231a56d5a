#include "cell_index.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace claydem::cpu {

static std::uint64_t spread_bits(std::uint32_t v) {
  std::uint64_t x = v & 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}

std::uint64_t morton3(std::uint32_t x, std::uint32_t y, std::uint32_t z) {
  return spread_bits(x) | spread_bits(y) << 1 | spread_bits(z) << 2;
}

void CellIndex::cell_of(Vec3 p, int c[3]) const {
  const double v[3] = {p.x - origin_.x, p.y - origin_.y, p.z - origin_.z};
  for (int a = 0; a < 3; ++a) {
    int ci = static_cast<int>(std::floor(v[a] / cell_[a]));
    if (periodic_[a]) {
      ci = ((ci % ncell_[a]) + ncell_[a]) % ncell_[a];
    } else {
      ci = std::clamp(ci, 0, ncell_[a] - 1);
    }
    c[a] = ci;
  }
}

void CellIndex::build(const std::vector<Vec3>& points, double cell_size, const Box& box) {
  const int n = static_cast<int>(points.size());
  Vec3 lo{1e300, 1e300, 1e300}, hi{-1e300, -1e300, -1e300};
  for (const auto& p : points) {
    lo = {std::min(lo.x, p.x), std::min(lo.y, p.y), std::min(lo.z, p.z)};
    hi = {std::max(hi.x, p.x), std::max(hi.y, p.y), std::max(hi.z, p.z)};
  }
  if (n == 0) lo = hi = {0, 0, 0};
  const double blo[3] = {box.lo.x, box.lo.y, box.lo.z}, bhi[3] = {box.hi.x, box.hi.y, box.hi.z};
  double o[3] = {lo.x, lo.y, lo.z};
  const double ext[3] = {hi.x - lo.x, hi.y - lo.y, hi.z - lo.z};
  for (int a = 0; a < 3; ++a) {
    periodic_[a] = box.periodic[a];
    if (periodic_[a]) {
      // Cells tile the period exactly, each at least cell_size wide.
      const double len = bhi[a] - blo[a];
      ncell_[a] = std::max(1, static_cast<int>(std::floor(len / cell_size)));
      cell_[a] = len / ncell_[a];
      o[a] = blo[a];
    } else {
      cell_[a] = cell_size;
      ncell_[a] = std::max(1, static_cast<int>(std::floor(ext[a] / cell_size)) + 1);
    }
  }
  origin_ = {o[0], o[1], o[2]};

  std::vector<std::uint64_t> key(n);
  for (int i = 0; i < n; ++i) {
    int c[3];
    cell_of(points[i], c);
    key[i] = morton3(c[0], c[1], c[2]);
  }
  order_.resize(n);
  std::iota(order_.begin(), order_.end(), 0);
  std::stable_sort(order_.begin(), order_.end(), [&](int a, int b) { return key[a] < key[b]; });
  keys_.resize(n);
  for (int i = 0; i < n; ++i) keys_[i] = key[order_[i]];

  table_.clear();
  const long long cells = static_cast<long long>(ncell_[0]) * ncell_[1] * ncell_[2];
  if (n > 0 && cells <= kTableCellsPerPoint * n) {
    table_.assign(cells, Range{0, 0});
    for (int i = 0; i < n;) {
      int j = i + 1;
      while (j < n && keys_[j] == keys_[i]) ++j;
      int c[3];
      cell_of(points[order_[i]], c);
      table_[(static_cast<size_t>(c[0]) * ncell_[1] + c[1]) * ncell_[2] + c[2]] = Range{i, j};
      i = j;
    }
  }
}

}  // namespace claydem::cpu
