// Particle-scale analysis of one configuration (paper sections 3.4-3.6, design section 5): platelet-to-platelet
// and platelet-to-wall contacts by class, cohesive face-to-face contacts, stacks, free platelets, bodies,
// coordination numbers, the stack-size distribution with its fractal dimension, and FF separations.
//
// Works on any PlateletState (a stored snapshot or the live state of a run): it needs only the shared sphere
// template, the walls and the box. Contacts are found geometrically (surface separation < cutoff), never from
// the backend's neighbour lists, so the result does not depend on the backend or on list skins.
#pragma once
#include <array>
#include <cmath>
#include <string>
#include <vector>

#include "claydem/force_law.hpp"
#include "claydem/platelet_template.hpp"
#include "claydem/system.hpp"

namespace claydem {

// How the FF separation of two platelets is measured (PlateletContact::ff_separation, ff_separation()).
enum class FFSeparation {
  kPaper,  // the paper's: the shorter of the two distances centre of mass -> the other's mid-plane, less t
  kMean,   // the mean of the two: symmetric, the mid-planes' separation halfway between the centres
};
const char* ff_separation_name(FFSeparation d);

struct AnalysisOptions {
  double cutoff = 0.010;               // um, a sphere pair interacts below this surface separation (law.cutoff)
  double parallel_tolerance_deg = 2.0; // a mixed contact is FF when the normals are within this angle
  double cohesive_separation = 0.002;  // um, r0: FF contacts at or below this separation are cohesive
  FFSeparation ff_separation = FFSeparation::kPaper;
  int fit_min_size = 1;                // fractal fit range: stack sizes fit_min_size <= L ...
  int fit_max_size = 0;                // ... <= fit_max_size (0: no upper limit) ...
  int fit_min_count = 1;               // ... with at least this many bodies of size >= L (1: every size)
  int threads = 0;                     // OpenMP threads (0: default)
};

enum ContactClass : int { kContactFF = 0, kContactEF = 1, kContactEE = 2, kContactFW = 3, kContactEW = 4 };

struct PlateletContact {
  int a = 0, b = 0;       // platelet indices (a < b) into the analysed state
  int cls = kContactFF;   // kContactFF / EF / EE
  int pairs = 0;          // interacting sphere pairs
  int ff = 0, ee = 0;     // pairs face-face, edge-edge
  int edge_a = 0;         // pairs edge sphere of a with face sphere of b
  int edge_b = 0;         // pairs face sphere of a with edge sphere of b
  double angle_deg = 0;   // angle between the platelet normals, 0..90
  double min_gap = 0;     // um, smallest sphere surface separation
  double ff_separation = 0;  // um, FF only: COM of one to the mid-plane of the other, less the thickness
                             // (the shorter direction, or the mean of both: AnalysisOptions::ff_separation)
  bool cohesive = false;  // FF and ff_separation <= r0
};

struct WallContact {
  int platelet = 0, wall = 0;
  int cls = kContactFW;   // kContactFW / EW
  int pairs = 0, face = 0, edge = 0;
  double angle_deg = 0;   // angle between the platelet's plane and the wall's tangent plane at the contact
  double min_gap = 0;
};

// N(>=L) and its power-law fit N ~ L^-D by least squares in log-log over the fit range. Without a fit (fewer
// than 2 distinct sizes in the range) D and the fit's statistics are NaN: written empty (CSV), null (JSON),
// "no fit" (text), never 0.
struct FractalFit {
  std::vector<int> sizes;          // distinct body sizes L, ascending
  std::vector<long long> count_ge; // N(>=L) for each
  std::vector<long long> count_eq; // N(=L) for each
  double D = NAN;                  // fractal dimension (minus the slope)
  double D_stderr = NAN;           // standard error of the slope (needs >= 3 points)
  double intercept = NAN;          // log10 N(>=1) of the fitted line
  double r2 = NAN;                 // coefficient of determination
  int range_lo = 1, range_hi = 0;  // the fit range asked for: sizes range_lo..range_hi (0: no upper limit)
  int min_count = 1;               // ... where N(>=L) >= min_count
  int fit_lo = 0, fit_hi = 0;      // sizes actually used (0: none)
  int points = 0;                  // number of (L, N) points in the fit
  bool has_fit() const { return points >= 2 && std::isfinite(D); }
};

struct AnalysisResult {
  int platelets = 0;
  std::vector<PlateletContact> contacts;    // sorted by (a, b)
  std::vector<WallContact> wall_contacts;   // sorted by (platelet, wall)
  std::array<long long, kNumLawClasses> count{};  // contacts per class FF, EF, EE, FW, EW
  long long cohesive_ff = 0;
  // Per platelet: stack index (-1: free), platelet-platelet contacts, wall contacts.
  std::vector<int> stack_id, degree, wall_degree;
  std::vector<int> stack_size;              // platelets in each stack (index = stack id), >= 2
  int stacks = 0, free_platelets = 0, bodies = 0;
  double coordination = 0;                  // 2 * platelet contacts / platelets
  double coordination_with_walls = 0;       // (2 * platelet contacts + wall contacts) / platelets
  long long body_contacts = 0;              // distinct pairs of bodies in contact (contacts inside a stack dropped)
  double body_coordination = 0;             // 2 * body_contacts / bodies
  std::vector<double> ff_separations;       // um, one per FF contact
  FractalFit fractal;
  double seconds = 0;                       // wall-clock time of analyze()
};

// Analyses one configuration. Periodic axes of `box` use the minimum image.
AnalysisResult analyze(const PlateletTemplate& t, const AnalysisOptions& o, const PlateletState& s,
                       const std::vector<Wall>& walls, const Box& box);

// --- building blocks, exposed for tests ---------------------------------------------------------------------

int classify_contact(const PlateletContact& c, double parallel_tolerance_deg);
// Face-to-face separation of platelets at displacement d = x_b - x_a (see PlateletContact::ff_separation).
double ff_separation(Vec3 d, Quat qa, Quat qb, double thickness, FFSeparation how = FFSeparation::kPaper);

// Connected components of the graph (n nodes, edges) with at least two nodes: component index per node
// (-1 for isolated nodes), numbered by their smallest node; `sizes` receives each component's size.
std::vector<int> group_components(int n, const std::vector<std::pair<int, int>>& edges, std::vector<int>& sizes);
// N(>=L) of the body sizes (a free platelet is a body of size 1) and the fit.
FractalFit fit_stack_sizes(const std::vector<int>& body_sizes, int fit_min_size, int fit_min_count,
                           int fit_max_size = 0);
// "D = 2.43 +- 0.12 (L 1..9, 5 points)" or "D: no fit (...)".
std::string describe_fit(const FractalFit& f);

const char* contact_class_name(int cls);

}  // namespace claydem
