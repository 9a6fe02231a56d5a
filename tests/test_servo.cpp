// The platen servo: its control law, its stress filter (against a model plant), its limits, and a target stress
// reached with bounded overshoot on a small elastic sample (three stacked platelets between the platens).
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "case.hpp"
#include "simulation.hpp"
#include "stages/fidelity.hpp"
#include "stages/servo.hpp"
#include "claydem/backend_registry.hpp"
#include "test_helpers.hpp"

namespace claydem::test {

std::string experiment_stack_case(const std::string& stages, const std::string& extra);  // test_experiment.cpp
Case experiment_case_from_text(const std::string& text, const std::string& name);

TEST(Servo, ControlLaw) {
  ServoSettings s;
  s.alpha = 0.5;
  s.band = 0;
  const double vmax = 0.1, area = 2.0, period = 1e-3;
  // No contact: full speed towards the target, either way.
  EXPECT_EQ(servo_speed(s, vmax, 10.0, 0.0, area, 0.0, period), vmax);
  EXPECT_EQ(servo_speed(s, vmax, 10.0, 12.0, area, 0.0, period), -vmax);
  // Stiff contact: G = alpha A / (k T); error halves per period against a rigid backing.
  const double k = 1e6;
  const double v = servo_speed(s, vmax, 10.0, 9.0, area, k, period);
  EXPECT_NEAR(v, 0.5 * area / (k * period) * 1.0, 1e-15);
  EXPECT_NEAR(v * period * k / area, 0.5, 1e-12);  // stress change in one period = alpha x error
  // Clamped to the speed limit.
  EXPECT_EQ(servo_speed(s, vmax, 10.0, 0.0, area, 1.0, period), vmax);
  // The band: within band x target the speed falls in proportion to the error.
  s.band = 0.5;
  EXPECT_NEAR(servo_speed(s, vmax, 10.0, 9.0, area, 0.0, period), vmax * 1.0 / 5.0, 1e-15);
  EXPECT_EQ(servo_speed(s, vmax, 10.0, 10.0, area, 0.0, period), 0.0);
  // Effective stiffness: the measured sample stiffness, bounded by the contact stiffness.
  EXPECT_EQ(servo_effective_stiffness(1e5, -1), 1e5);
  EXPECT_EQ(servo_effective_stiffness(1e5, 1e6), 1e5);
  EXPECT_EQ(servo_effective_stiffness(1e5, 10.0), 100.0);
  EXPECT_EQ(servo_effective_stiffness(1e5, 500.0), 500.0);
  EXPECT_EQ(servo_effective_stiffness(0.0, 500.0), 0.0);
}

TEST(Servo, FilterIsAnExponentialMean) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  EXPECT_EQ(servo_filter_step(nan, 0.3, 1e-3, 0.02), 0.3);  // first sample: starts from it
  EXPECT_EQ(servo_filter_step(0.1, 0.3, 1e-3, 0.0), 0.3);   // off: each period's stress
  EXPECT_NEAR(servo_filter_step(0.1, 0.3, 1e-3, 0.02), 0.1 + (1 - std::exp(-0.05)) * 0.2, 1e-15);
  // Step response after time t: 1 - exp(-t / tau), whatever the period.
  for (double period : {1e-4, 1e-3}) {
    double f = 0;
    const int n = static_cast<int>(std::lround(0.04 / period));
    for (int i = 0; i < n; ++i) f = servo_filter_step(f, 1.0, period, 0.02);
    EXPECT_NEAR(f, 1 - std::exp(-2.0), 1e-12) << period;
  }
  // The gain bound A / (4 k tau) when it is the smallest.
  ServoSettings s;
  s.band = 0;
  const double area = 2.0, k = 1e4, period = 1e-4, tau = 0.02;
  EXPECT_NEAR(servo_speed(s, 1.0, 10.0, 9.0, area, k, period, tau), area / (4 * k * tau), 1e-15);
  EXPECT_NEAR(servo_speed(s, 1.0, 10.0, 9.0, area, k, period, 0.0), s.alpha * area / (k * period), 1e-12);
}

namespace {

// A model plant for the servo loop: a kinematic platen on a sample of stiffness k (stress = k * compression / A),
// whose measured stress carries a vibration of amplitude `vib` kPa and period `vib_period` us (case B's at
// 0.2 kPa: std 0.13 kPa, -0.42 ... +0.64 kPa, at about 0.07 us, docs/speed-accuracy.md, "The servo's stress
// filter"; the tests use a harsher sine of 0.3 kPa). Returns the
// true stress at every servo update.
std::vector<double> model_loop(double filter_time, double vib, double vib_period, int updates) {
  ServoSettings s;  // alpha 0.5, band 0.5
  const double k = 1e5, area = 78.5, period = 3e-3, v_max = 5e-3, target = 0.2;
  double z = 0, filtered = std::numeric_limits<double>::quiet_NaN(), v = 0;
  std::vector<double> truth;
  for (int i = 0; i < updates; ++i) {
    z += v * period;
    const double sigma = k * z / area;
    truth.push_back(sigma);
    const double measured = sigma + vib * std::sin(2 * M_PI * i * period / vib_period);
    filtered = servo_filter_step(filtered, measured, period, filter_time);
    v = servo_speed(s, v_max, target, filtered, area, k, period, filter_time);
  }
  return truth;
}

}  // namespace

// With the filter the loop is critically damped on a steady stress (it reaches the target without overshoot),
// and on a vibrating stress the platen follows the vibration far less: the true stress swings several times
// less than with each period's stress as input (the limit cycle case B's platen rang in at 0.2 kPa).
TEST(Servo, FilteredLoopIsDampedAndDoesNotChaseTheVibration) {
  const double tau = 20 * 1.446e-3;  // the default, 20 contact periods of case B
  const std::vector<double> calm = model_loop(tau, 0.0, 0.07, 4000);
  const double peak = *std::max_element(calm.begin(), calm.end());
  EXPECT_LT(peak, 0.2 * 1.005) << "overshoot on a steady stress";
  size_t reached = 0;
  while (reached < calm.size() && calm[reached] < 0.2 * 0.98) ++reached;
  EXPECT_LT(reached * 3e-3, 40 * tau) << "within 2 % of the target only after " << reached * 3e-3 << " us";
  auto swing = [](const std::vector<double>& t) {  // the true stress's range over the second half
    const auto [lo, hi] = std::minmax_element(t.begin() + t.size() / 2, t.end());
    return *hi - *lo;
  };
  const double filtered = swing(model_loop(tau, 0.3, 0.07, 4000));
  const double unfiltered = swing(model_loop(0.0, 0.3, 0.07, 4000));
  std::cout << "servo model: true-stress swing " << filtered << " kPa filtered, " << unfiltered << " kPa unfiltered\n";
  EXPECT_LT(filtered, 0.25 * unfiltered);
  EXPECT_LT(filtered, 0.05) << "the true stress swings beyond +-12 % of the 0.2 kPa target";
}

// Case B's calibrated law with one platelet: the template and law the servo's limits and stiffness come from.
static Case law_b_case() {
  return experiment_case_from_text(std::string("include = [\"") + CLAYDEM_SOURCE_DIR +
                                       "/cases/paper/laws/B.toml\"]\n[scene]\nsource = \"explicit\"\n"
                                       "[[scene.platelet]]\npos = [0.0, 0.0, 0.0]\n",
                                   "lawB.toml");
}

TEST(Servo, LimitsFollowTheLawStiffness) {
  const Case c = law_b_case();
  const PlateletTemplate t = make_template(c);
  const LawTable law = make_law_table(c);
  double s0 = 0, k = 0;
  ff_equilibrium(t, law, s0, k);
  EXPECT_NEAR(s0, 0.002, 2e-4);  // the calibrated r0, not the outer zero before the long-range hump
  EXPECT_GT(k, 1e5);
  ServoSettings s;
  s.speed_fraction = 0.1;
  const ServoLimits l = servo_limits(s, s0, k, t.mass);
  EXPECT_NEAR(l.contact_period, 2 * M_PI * std::sqrt(t.mass / k), 1e-15);
  EXPECT_NEAR(l.v_max_contact, 0.1 * s0 / l.contact_period, 1e-15);
  // The inertial cap lowers the limit at low stress.
  s.inertial_cap = 1e-3;
  const double v = servo_speed_limit(s, l, 0.1, 2.0, 2.6, 1.0);
  EXPECT_NEAR(v, std::min(l.v_max_contact, 1e-3 * 2.0 * std::sqrt(0.1 / 2.6)), 1e-15);
  EXPECT_NEAR(v / 2.0 * 1.0 * std::sqrt(2.6 / 0.1), 1e-3, 1e-12);
  // A platen at the capped speed is quasi-static by the fidelity test, whichever way the rounding went (the
  // reference preset's cap is the threshold, and its runs warned "1.000e-03 > 0.001"), for many stresses and
  // heights; a speed 0.1 % above the cap is not.
  int checked = 0;
  const ServoLimits fast{1e9, l.contact_period};  // the contact limit out of the way: the cap binds
  for (double sigma : {0.2, 0.8, 3.2, 12.8, 0.037})
    for (double h : {0.9, 1.646, 3.0, 7.77}) {
      const double vc = servo_speed_limit(s, fast, sigma, h, 2.6, 1.0);
      const double i_cap = inertial_number(vc, h, 1.0, 2.6, sigma);
      EXPECT_NEAR(i_cap, 1e-3, 1e-15) << sigma << " " << h;
      EXPECT_FALSE(inertial_number_exceeds(i_cap, 1e-3)) << sigma << " " << h;
      EXPECT_TRUE(inertial_number_exceeds(inertial_number(1.001 * vc, h, 1.0, 2.6, sigma), 1e-3)) << sigma << " " << h;
      ++checked;
    }
  EXPECT_EQ(checked, 20);
}

// The three-platelet stack under one compress stage with these targets (a TOML list) and time limit per target, the
// servo tests' settings otherwise; and the options the tests run it with (CPU, two threads, in memory, quiet).
std::string servo_stack_case(const std::string& targets, const std::string& max_time) {
  const std::string stages = "\n[[stages]]\ntype = \"compress\"\nname = \"load\"\ntargets = " + targets +
                             "\nmax_time = " + max_time +
                             "\ncheck_interval = 0.001\nlocal_damping = 0.2\ntolerance = 0.03\nunbalanced = 0.05\n"
                             "consecutive = 5\napproach_gap = 0.01\n"
                             "servo = { alpha = 0.5, speed_fraction = 0.03, interval = 20 }\n";
  std::string text = experiment_stack_case(stages.c_str(), "");
  text.replace(text.find("interval_seconds = 0\n"), 21, "interval_seconds = 0\nexact_resume = false\n");
  return text;
}
RunOptions servo_test_options() {
  RunOptions o;
  o.backend = "cpu";
  o.quiet = true;
  o.write_outputs = false;
  o.threads = 2;
  return o;
}

TEST(Servo, ReachesTheTargetWithBoundedOvershootOnAStack) {
  Case c = experiment_case_from_text(servo_stack_case("[20.0, 40.0]", "3.0"), "servo.toml");
  RunOptions o = servo_test_options();
  std::vector<std::pair<double, double>> trace;  // (target, sigma) at every check
  double target = 0;
  o.on_check = [&](const Simulation& s) {
    const auto& p = s.progress();
    target = s.config().stages[0].programme[p.target];
    trace.emplace_back(target, p.last_sigma);
  };
  Simulation sim(std::move(c), o);
  sim.run();
  ASSERT_EQ(sim.results().size(), 2u);
  for (const auto& r : sim.results()) {
    EXPECT_TRUE(r.criterion_met) << r.name;
    EXPECT_NEAR(r.sigma_top, r.target, 0.03 * r.target) << r.name;
  }
  ASSERT_GT(trace.size(), 10u);
  double worst = 0;
  size_t iw = 0;
  for (size_t i = 0; i < trace.size(); ++i)
    if (trace[i].second / trace[i].first - 1.0 > worst) { worst = trace[i].second / trace[i].first - 1.0; iw = i; }
  if (getenv("CLAYDEM_TEST_VERBOSE"))
    for (size_t i = 0; i < trace.size(); ++i) printf("%zu %g %g\n", i, trace[i].first, trace[i].second);
  std::cout << "servo test: " << trace.size() << " checks, worst overshoot " << worst * 100 << " % at check " << iw << "\n";
  EXPECT_LT(worst, 0.25) << "overshoot " << worst * 100 << " % of the target";
}

// The platen stiffness the servo uses every period: summed per platelet in parallel with a plane pre-filter; it
// must count the same spheres and sum to the serial sphere-by-sphere value (brute force, here) for platelets
// lying on, tilted against and floating above a plane, and against the cylinder (no pre-filter there).
TEST(Servo, WallStiffnessMatchesBruteForce) {
  const Case c = law_b_case();
  const PlateletTemplate t = make_template(c);
  const LawTable law = make_law_table(c);
  const double cut = law.shape.cutoff, s0 = 0.002;
  Wall top;
  top.type = WallType::Plane;
  top.point = {0, 0, 3.0};
  top.normal = {0, 0, -1};
  Wall cyl;
  cyl.type = WallType::CylinderInside;
  cyl.point = {0, 0, 0};
  cyl.radius = 2.5;
  PlateletState s;
  const double max_radius = *std::max_element(t.radius.begin(), t.radius.end());  // half a flat platelet's thickness
  for (int k = 0; k < 90; ++k) {
    const double tilt = (k % 9) * 0.02, az = 0.7 * k;
    const Quat q = quat_from_axis_angle(Vec3{std::cos(az), std::sin(az), 0}, tilt);
    const double rho = 2.5 - 0.5 - s0 - 0.001 * (k % 5);  // rims at the cylinder, some in reach
    const Vec3 x{rho * std::cos(1.3 * k), rho * std::sin(1.3 * k), 3.0 - max_radius - s0 - 0.002 * (k % 7)};
    s.add(x, q);
  }
  s.add(Vec3{0, 0, 1.0}, Quat{1, 0, 0, 0});  // far from both
  for (const Wall* w : {&top, &cyl}) {
    double k_ref = 0;
    int n_ref = 0;
    for (int p = 0; p < s.count(); ++p) {
      const Mat3 R = rotation_matrix(s.quat[p]);
      bool any = false;
      for (int i = 0; i < t.count(); ++i) {
        Vec3 dir;
        const double r = wall_separation(static_cast<int>(w->type), w->point, w->normal, w->radius,
                                         s.pos[p] + R * t.offsets_of_platelet(s.id[p])[i], t.radius[i], dir);
        if (r >= cut) continue;
        any = true;
        k_ref += std::max(0.0, law_stiffness(law.cls[wall_class(t.kind[i])], law.shape, r));
      }
      n_ref += any;
    }
    int n = -1;
    const double k = wall_tangent_stiffness(t, law, s, *w, &n);
    EXPECT_GT(n_ref, 10) << "the configuration must put platelets in reach of the wall";
    EXPECT_LT(n_ref, s.count());
    EXPECT_EQ(n, n_ref);
    EXPECT_NEAR(k, k_ref, 1e-12 * k_ref);
    EXPECT_EQ(wall_tangent_stiffness(t, law, s, *w), k) << "the same value on every call (fixed summation order)";
  }
}

// A CPU backend that forms the platen stiffness itself, as the CUDA backend does beside its state
// (Backend::stiffness_wall / wall_stiffness): here from its own download (not counted in `downloads`), times `scale`
// (0: it forms none, as the CPU backend). Everything else is the CPU backend's.
class StiffnessFormingBackend final : public Backend {
 public:
  StiffnessFormingBackend(const BackendOptions& o, double scale) : inner_(make_backend(o)), scale_(scale) {}
  std::string name() const override { return inner_->name(); }
  void initialize(const BackendSetup& setup, const PlateletState& state) override {
    setup_ = setup;
    inner_->initialize(setup, state);
  }
  void upload(const PlateletState& state) override { inner_->upload(state); }
  void download(PlateletState& state) override {
    ++downloads;
    inner_->download(state);
  }
  void set_walls(const std::vector<Wall>& walls) override { inner_->set_walls(walls); }
  std::vector<Wall> walls() const override { return inner_->walls(); }
  void compute_forces() override { inner_->compute_forces(); }
  void advance(int n_steps, const Dynamics& dyn) override { inner_->advance(n_steps, dyn); }
  void scale_velocities(double factor) override { inner_->scale_velocities(factor); }
  StepReport report() override { return inner_->report(); }
  double potential_energy() override { return inner_->potential_energy(); }
  void stiffness_wall(int w) override {
    named.push_back(w);
    wall_ = w;
  }
  double wall_stiffness(int w) override {
    if (!(scale_ > 0) || w < 0 || w != wall_) return std::numeric_limits<double>::quiet_NaN();
    ++formed;
    PlateletState s;
    inner_->download(s);
    return scale_ * wall_tangent_stiffness(setup_.tmpl, setup_.law, s, inner_->walls()[w]);
  }
  long long downloads = 0, formed = 0;
  std::vector<int> named;

 private:
  std::unique_ptr<Backend> inner_;
  double scale_;
  BackendSetup setup_;
  int wall_ = -1;
};

// The compress stage takes the platen stiffness from a backend that forms it (the CUDA backend's path, no download
// of the platelets) and downloads only from one that does not: with the same value the loading is the CPU backend's
// to the bit, and with twice the value (half the servo gain while the stiffness bounds it) it is not, so the value is
// what the servo uses. The stage names the top platen when it starts and withdraws the name when it ends.
TEST(Servo, UsesTheBackendsPlatenStiffness) {
  const std::string text = servo_stack_case("[20.0]", "0.3");
  struct Outcome {
    std::vector<double> sigma;  // at every check
    long long steps = 0, downloads = 0, formed = 0;
    std::vector<int> named;
  };
  auto run = [&](double scale) {  // scale 0: the CPU backend's behaviour, no stiffness formed
    Case c = experiment_case_from_text(text, "servo.toml");
    RunOptions o = servo_test_options();
    Outcome out;
    StiffnessFormingBackend* forming = nullptr;
    o.make_backend = [&](const BackendOptions& b) {
      auto p = std::make_unique<StiffnessFormingBackend>(b, scale);
      forming = p.get();
      return std::unique_ptr<Backend>(std::move(p));
    };
    o.on_check = [&](const Simulation& s) { out.sigma.push_back(s.progress().last_sigma); };
    Simulation sim(std::move(c), o);
    sim.run();
    out.steps = sim.progress().step;
    out.downloads = forming->downloads, out.formed = forming->formed, out.named = forming->named;
    return out;
  };
  const Outcome plain = run(0), same = run(1.0), doubled = run(2.0);
  ASSERT_GT(plain.sigma.size(), 50u);
  EXPECT_GT(*std::max_element(plain.sigma.begin(), plain.sigma.end()), 1.0) << "kPa: the platen must bear load";
  EXPECT_EQ(same.sigma, plain.sigma) << "the same stiffness from the backend: the same loading, bit for bit";
  EXPECT_EQ(same.steps, plain.steps);
  EXPECT_EQ(plain.formed, 0);
  EXPECT_GT(same.formed, 100) << "every servo period asks the backend";
  EXPECT_EQ(plain.downloads - same.downloads, same.formed) << "and downloads the platelets for none of them";
  ASSERT_EQ(same.named.size(), 2u);
  EXPECT_EQ(same.named.back(), -1) << "withdrawn at the stage's end";
  EXPECT_GE(same.named.front(), 0) << "the top platen named at its start";
  EXPECT_NE(doubled.sigma, plain.sigma) << "the servo acts on the backend's value";
}

}  // namespace claydem::test

