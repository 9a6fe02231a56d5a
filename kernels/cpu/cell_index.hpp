// Points binned into cubic cells, sorted by the Morton code of their cell so that neighbours in space are
// neighbours in memory; neighbour cells are found by binary search in the sorted keys, so memory is O(N)
// whatever the extent of the scene (a dilute 20 um column would need millions of empty dense-grid cells).
#pragma once
#include <algorithm>
#include <cstdint>
#include <vector>

#include "claydem/system.hpp"

namespace claydem::cpu {

std::uint64_t morton3(std::uint32_t x, std::uint32_t y, std::uint32_t z);

class CellIndex {
 public:
  // Bins `points`; `order` then lists point indices sorted by cell key.
  void build(const std::vector<Vec3>& points, double cell_size, const Box& box);
  // Calls f(j) for every point j in the 27 cells around p (each cell once, also when periodic axes have
  // fewer than 3 cells). The caller filters by distance.
  template <class F>
  void for_each_near(Vec3 p, F&& f) const;
  // The same cells as ranges [first, last) of positions in the sorted order (each cell once, at most 27);
  // returns how many were written. One call serves every point of a cell.
  struct Range {
    int first, last;
  };
  int ranges_near(Vec3 p, Range out[27]) const;

  const std::vector<int>& order() const { return order_; }
  const std::vector<std::uint64_t>& keys() const { return keys_; }

 private:
  void cell_of(Vec3 p, int c[3]) const;
  double cell_[3] = {1, 1, 1};  // per axis: periodic axes stretch theirs to tile the period
  Vec3 origin_{0, 0, 0};
  int ncell_[3] = {1, 1, 1};
  bool periodic_[3] = {false, false, false};
  std::vector<int> order_;
  std::vector<std::uint64_t> keys_;  // sorted
  // Where the grid has few cells per point (at most kTableCellsPerPoint), a direct table by linear cell
  // index of each cell's range in the sorted order replaces the binary searches; dilute scenes spanning
  // a large empty volume keep the O(N) memory of the sorted keys alone.
  static constexpr long long kTableCellsPerPoint = 8;
  std::vector<Range> table_;
};

template <class F>
void CellIndex::for_each_near(Vec3 p, F&& f) const {
  Range r[27];
  const int n = ranges_near(p, r);
  for (int i = 0; i < n; ++i)
    for (int j = r[i].first; j < r[i].last; ++j) f(order_[j]);
}

inline int CellIndex::ranges_near(Vec3 p, Range out[27]) const {
  int c[3];
  cell_of(p, c);
  int cand[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}}, ncand[3] = {0, 0, 0};
  for (int a = 0; a < 3; ++a) {
    ncand[a] = 0;
    for (int d = -1; d <= 1; ++d) {
      int v = c[a] + d;
      if (periodic_[a]) {
        v = ((v % ncell_[a]) + ncell_[a]) % ncell_[a];
      } else if (v < 0 || v >= ncell_[a]) {
        continue;
      }
      bool dup = false;
      for (int k = 0; k < ncand[a]; ++k) dup |= cand[a][k] == v;
      if (!dup) cand[a][ncand[a]++] = v;
    }
  }
  int n = 0;
  if (!table_.empty()) {
    for (int i = 0; i < ncand[0]; ++i)
      for (int j = 0; j < ncand[1]; ++j)
        for (int k = 0; k < ncand[2]; ++k) {
          const Range r = table_[(static_cast<size_t>(cand[0][i]) * ncell_[1] + cand[1][j]) * ncell_[2] + cand[2][k]];
          if (r.last > r.first) out[n++] = r;
        }
    return n;
  }
  for (int i = 0; i < ncand[0]; ++i)
    for (int j = 0; j < ncand[1]; ++j)
      for (int k = 0; k < ncand[2]; ++k) {
        const std::uint64_t key = morton3(cand[0][i], cand[1][j], cand[2][k]);
        auto lo = std::lower_bound(keys_.begin(), keys_.end(), key);
        auto hi = lo;
        while (hi != keys_.end() && *hi == key) ++hi;
        if (hi != lo) out[n++] = Range{static_cast<int>(lo - keys_.begin()), static_cast<int>(hi - keys_.begin())};
      }
  return n;
}

}  // namespace claydem::cpu
