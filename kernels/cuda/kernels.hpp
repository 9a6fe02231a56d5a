// Plain views of the device buffers and the launchers the CUDA backend calls. Each kernel file documents its
// thread-to-work mapping, its reduction and its determinism. Included only by .cu files.
#pragma once
#include "gpu_runtime.hpp"

#include <cstdint>

#include "claydem/force_law.hpp"
#include "claydem/rigid_body.hpp"
#include "claydem/system.hpp"
#include "claydem/vec.hpp"

namespace claydem::cuda {

constexpr int kMaxWalls = 8;
constexpr int kAccStride = 8;  // per platelet: fx fy fz tx ty tz sum|f| (pad)
constexpr int kWallStride = 4; // per wall: force on the wall (3), sum of normal law forces
// Fixed point: 2^-38 nN (3.6e-12 nN) resolution, so a platelet's ~3000 rounded pair forces stay ~1e-12 of
// its force; range +-3.4e7 nN (or nN um) per platelet or wall sum, beyond any force of a run that has not
// diverged (1280 kPa on a platelet is ~1e3 nN).
constexpr double kFixedScale = 274877906944.0;  // 2^38
constexpr double kFixedInv = 1.0 / 274877906944.0;
// Out-of-range guard of the fixed-point sums (StepReport::sum_out_of_range), conservative: a flag when one sphere
// row, wall item or platelet pair adds a magnitude sum of 2^20 nN or more (a single rounded value beyond 2^25 would
// saturate, and two such could cancel), or when a platelet's decoded magnitude sum is negative or above 2^24 (it
// wrapped, or is near the range). No flag implies no overflow while every platelet's magnitude sum stays below
// 2^20 nN; beyond that the flag may come before the range is reached, which only a diverged run does.
constexpr double kFixedLimit = 1048576.0;      // 2^20 nN, per row, wall item or platelet pair
constexpr double kFixedSumLimit = 16777216.0;  // 2^24 nN, per platelet

struct BoxView {
  bool periodic[3];
  bool any;
  double len[3], inv_len[3];
};

CLAYDEM_HD Vec3 box_min_image(const BoxView& b, Vec3 d) {
  if (b.periodic[0]) d.x -= b.len[0] * rint(d.x * b.inv_len[0]);
  if (b.periodic[1]) d.y -= b.len[1] * rint(d.y * b.inv_len[1]);
  if (b.periodic[2]) d.z -= b.len[2] * rint(d.z * b.inv_len[2]);
  return d;
}

struct WallsView {
  int n;
  int type[kMaxWalls];
  Vec3 point[kMaxWalls], normal[kMaxWalls];
  double radius[kMaxWalls];
  double speed[kMaxWalls];  // planes move along their normal (the rigid path moves them on the device)
};

struct TemplateView {
  const Vec3* offset;  // all variants, n per variant
  const double4_32a* off4;  // the same offsets with w = radius (negative: edge sphere), for the rigid path
  const double* radius;
  const unsigned char* kind;
  int n;
  int bits;  // packed sphere id = platelet << bits | template index
  double mass;
  Vec3 inertia;
  double bounding_radius;
  double max_radius;
};

struct PlateletsView {
  int n;
  Vec3 *pos, *vel, *angmom, *force, *torque, *ref_pos;
  Quat *quat, *ref_quat;
  Mat3* rot;
  double* contact;
  const int* offset_base;  // per platelet: index of its template variant's first sphere in TemplateView::offset
  Vec3* prune_pos;         // poses at the last prune of the neighbour list
  Quat* prune_quat;
};

// Per-evaluation accumulators, zeroed by one memset: platelets x kAccStride words, walls x kWallStride
// words (long long in fixed mode, double otherwise), then counters.
struct AccView {
  void* plate;       // n x kAccStride
  void* wall;        // kMaxWalls x kWallStride
  // [0] sphere-pair hits (sphere path: full list, twice per pair; rigid path: once), [1] wall pairs,
  // [2] evaluations below law r_min (sphere pairs and wall pairs), [3] unused; then energy.
  unsigned long long* counters;
  double* energy;
};

struct GridView {
  double origin[3], cell[3];
  int ncell[3];
  bool periodic[3];
  const int* start;
  const int* end;
};

struct SpheresView {
  int n;                     // active spheres
  const unsigned* id;        // packed (platelet, template), Morton order
  double4_32a* pos;              // world position, w = radius (negative: edge sphere)
  const int* count;          // neighbours per sphere
  const int* nbr;            // column-major: entry k of sphere i at nbr[k * n + i]
  int cap;
};

// --- neighbours.cu ---
void launch_broad_phase(const PlateletsView& p, const BoxView& box, const WallsView& walls, double plate_reach,
                        double wall_reach, unsigned char* active, unsigned char* near_wall, cudaStream_t s);
void launch_sphere_keys(const PlateletsView& p, const TemplateView& t, const int* active_list, int n_spheres,
                        const GridView& g, unsigned long long* keys, int* vals, cudaStream_t s);
void launch_gather_ids(const int* sorted_vals, const int* active_list, int n_spheres, const TemplateView& t,
                       unsigned* ids, cudaStream_t s);
void launch_cell_ranges(const unsigned long long* sorted_keys, int n_spheres, const GridView& g, int* start,
                        int* end, cudaStream_t s);
// Copies into the inner list (same layout and capacity) the entries of `outer` within reach_extra of contact at
// the current positions; counters[0] += entries kept.
void launch_prune_list(const SpheresView& outer, const BoxView& box, double reach_extra, int* count_in, int* nbr_in,
                       unsigned long long* counters, cudaStream_t s);
// Writes up to cap entries per sphere; counters: [0] max count, [1] total entries.
void launch_build_list(const SpheresView& sp, const unsigned long long* sorted_keys, const GridView& g,
                       const BoxView& box, const TemplateView& t, double reach_extra, int* count, int* nbr,
                       int cap, unsigned long long* counters, cudaStream_t s);

// --- pair_forces.cu ---
void launch_sphere_positions(const SpheresView& sp, const PlateletsView& p, const TemplateView& t, cudaStream_t s);
void launch_pair_forces(const SpheresView& sp, const PlateletsView& p, const TemplateView& t, const BoxView& box,
                        const LawTable& law, LawForm form, const AccView& acc, bool mixed, bool fixed, bool energy,
                        cudaStream_t s);
// walls: a device copy (the rigid path moves the platens on the device between host synchronisations).
void launch_wall_forces(const int2* items, int n_items, const PlateletsView& p, const TemplateView& t,
                        const WallsView* walls, const LawTable& law, const AccView& acc, bool fixed, bool energy,
                        cudaStream_t s);

// --- integrate.cu ---
void launch_rotations(const PlateletsView& p, cudaStream_t s);
// Sets bit 0 of flag when some sphere may have moved half the skin since the last rebuild (rebuild), bit 1 when
// half the inner skin since the last prune (prune).
void launch_scale_velocities(const PlateletsView& p, double factor, cudaStream_t s);
void launch_kick_drift(const PlateletsView& p, const TemplateView& t, const Dynamics& dyn, double half_skin,
                       double half_inner_skin, int* flag, cudaStream_t s);
struct RigidStatus;
// Turns the accumulators into forces/torques (and wall forces, added to wall_sum when accumulate), then
// kicks by dt/2 when kick is set. Clears the rebuild/prune flag (when given) for the next step; clear_acc
// zeroes the platelet and wall accumulators after reading them; status (when given) records non-finite sums.
void launch_finish(const PlateletsView& p, const TemplateView& t, const AccView& acc, int n_walls, bool fixed,
                   bool kick, const Dynamics& dyn, bool accumulate, double* wall_now, double* wall_sum,
                   int* rebuild_flag, cudaStream_t s, bool clear_acc = false, RigidStatus* status = nullptr);

}  // namespace claydem::cuda
