// Time stepping of the CPU backend: kick(h/2) - drift(h) - forces - kick(h/2) per platelet
// (include/claydem/rigid_body.hpp). Thread mapping: one platelet per iteration, static schedule; platelet loops
// run on one thread below kParallelPlatelets, where a fork/join would cost more than the loop.
#include <omp.h>

#include <cmath>
#include <stdexcept>

#include "cpu_backend.hpp"

namespace claydem::cpu {

namespace {
constexpr int kParallelPlatelets = 1024;

bool finite(Vec3 v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }
bool finite(Quat q) { return std::isfinite(q.w) && std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z); }
}  // namespace

void CpuBackend::advance(int n_steps, const Dynamics& dyn) {
  if (!(dyn.dt > 0)) throw std::invalid_argument("advance: time step must be positive");
  if (!forces_valid_) evaluate(false, nullptr);
  reset_guards();  // the guards cover the steps of this call
  const PlateletTemplate& t = setup_.tmpl;
  const int nP = static_cast<int>(pos_.size());
  const double h = 0.5 * dyn.dt;
  for (auto& f : wall_force_sum_) f = {0, 0, 0};
  for (auto& f : wall_normal_sum_) f = 0;
  wall_force_samples_ = 0;
  for (int step = 0; step < n_steps; ++step) {
    double t0 = omp_get_wtime();
    bool bad = false;
#pragma omp parallel for num_threads(threads_) schedule(static) reduction(|| : bad) if (nP >= kParallelPlatelets)
    for (int p = 0; p < nP; ++p) {
      kick(vel_[p], angmom_[p], quat_[p], force_[p], torque_[p], t.mass, t.inertia, dyn.gravity, dyn.damping, h);
      drift(pos_[p], quat_[p], angmom_[p], vel_[p], t.inertia, dyn.dt);
      bad = bad || !(finite(pos_[p]) && finite(quat_[p]) && finite(vel_[p]) && finite(angmom_[p]));
    }
    guard_nonfinite_ = guard_nonfinite_ || bad;
    for (auto& w : walls_)
      if (w.type == WallType::Plane && w.speed != 0.0) w.point += (w.speed * dyn.dt) * w.normal;
    times_.integrate += omp_get_wtime() - t0;
    evaluate(false, nullptr);
    t0 = omp_get_wtime();
#pragma omp parallel for num_threads(threads_) schedule(static) reduction(|| : bad) if (nP >= kParallelPlatelets)
    for (int p = 0; p < nP; ++p) {
      kick(vel_[p], angmom_[p], quat_[p], force_[p], torque_[p], t.mass, t.inertia, dyn.gravity, dyn.damping, h);
      bad = bad || !(finite(vel_[p]) && finite(angmom_[p]));
    }
    guard_nonfinite_ = guard_nonfinite_ || bad;
    for (size_t w = 0; w < walls_.size(); ++w) {
      wall_force_sum_[w] += wall_force_[w];
      wall_normal_sum_[w] += wall_normal_[w];
    }
    ++wall_force_samples_;
    ++steps_;
    times_.integrate += omp_get_wtime() - t0;
  }
  last_gravity_ = dyn.gravity;
}

}  // namespace claydem::cpu
