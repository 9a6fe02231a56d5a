// `claydem calibrate`: platelet-level targets (paper Table 1 or a targets file) -> sphere-level law
// fragments, with the target-vs-achieved table, curves CSV and plot. See docs/CALIBRATION.md.
#include <fmt/format.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "calibration/calibration.hpp"
#include "case.hpp"
#include "commands.hpp"
#include "config_io.hpp"

namespace claydem {

namespace {

std::vector<std::string> split_ids(const std::string& s) {
  std::vector<std::string> out;
  if (s == "all") return calib::paper_case_ids();
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}


}  // namespace

void add_calibrate_command(CLI::App& app) {
  auto* cmd = app.add_subcommand(
      "calibrate", "Fit the sphere-level law (A, B, ell per class) to platelet-level targets (r0, F_A, F_R)");
  static std::string case_file, targets = "B", targets_file, out = "calibration", fragment_dir;
  static std::vector<std::string> sets;
  static std::vector<int> samples;
  static bool no_plot = false, shear = false, unjittered = false, moving_flip = false;
  static long long moving_seed = -1;
  static std::vector<double> shear_loads{1.0};
  static int shear_steps = 50;
  cmd->add_option("case", case_file,
                  "Case file giving [platelet] and the law shape [law] (default: the embedded demo case)");
  cmd->add_option("--targets", targets, "Paper Table 1 case(s): A..F, a comma list, or 'all'")->capture_default_str();
  cmd->add_option("--targets-file", targets_file, "TOML targets file instead ([FF] r0, F_A, F_R; [EF]; [EE]; ...)");
  cmd->add_option("--out", out, "Output directory (fragments, CSV, PNG, report)")->capture_default_str();
  cmd->add_option("--fragment-dir", fragment_dir, "Also write the fragments <ID>.toml here (e.g. cases/paper/laws)");
  cmd->add_option("--samples", samples, "Samples per configuration FF EF EE FW EW (default 256 64 256 32 32)")
      ->expected(5);
  cmd->add_option("--set", sets, "Override a case key, e.g. --set platelet.jitter=0");
  cmd->add_flag("--unjittered", unjittered, "Use the lattice-aligned template (comparison only)");
  cmd->add_option("--moving-seed", moving_seed,
                  "Diagnostic: the moving platelet uses a template jittered with this seed (per-platelet jitter); "
                  "the fragments are then not for a shared-template run");
  cmd->add_flag("--moving-flip", moving_flip,
                "Diagnostic: the moving platelet is turned upside down (rotation by pi about its x axis)");
  cmd->add_flag("--no-plot", no_plot, "Do not run scripts/plot_calibration.py");
  cmd->add_flag("--shear", shear, "Also run the FF shear scene (sliding friction) for each case");
  cmd->add_option("--shear-loads", shear_loads, "Normal loads of the shear scene, nN")->capture_default_str();
  cmd->add_option("--shear-steps", shear_steps, "Tangential steps over 0.1 um")->capture_default_str();
  cmd->callback([] {
    using clock = std::chrono::steady_clock;
    const auto t0 = clock::now();
    Case c = case_file.empty() ? read_case_string(demo_case_text(), "<embedded demo case>", sets)
                               : read_case_file(case_file, sets);
    if (unjittered) c.platelet.jitter_enabled = false;
    const PlateletTemplate t = make_template(c);
    PlateletTemplate tb = t;
    if (moving_seed >= 0) {
      if (!c.template_file.empty()) throw calib::CalibrationError("--moving-seed needs the generated template");
      TemplateParams p = c.platelet;
      p.seed = static_cast<std::uint64_t>(moving_seed);
      tb = make_hexagonal_platelet(p);
    }
    if (moving_flip)
      for (auto& o : tb.offset) o = {o.x, -o.y, -o.z};
    const bool diagnostic = moving_seed >= 0 || moving_flip;
    calib::SampleOptions opt;
    if (!samples.empty())
      for (int k = 0; k < kNumLawClasses; ++k) opt.samples[k] = samples[k];
    for (int k = 0; k < kNumLawClasses; ++k)
      if (opt.samples[k] < 1) throw calib::CalibrationError("--samples: every count must be >= 1");

    std::vector<calib::CaseTargets> all;
    if (!targets_file.empty()) {
      all.push_back(calib::read_targets_file(targets_file));
    } else {
      for (const auto& id : split_ids(targets)) all.push_back(calib::paper_targets(id));
    }
    for (const auto& tg : all) calib::validate_targets(tg, c.law_shape);
    std::filesystem::create_directories(out);
    if (!fragment_dir.empty()) std::filesystem::create_directories(fragment_dir);

    std::cout << fmt::format("template: {} spheres ({} face, {} edge), jitter {}\n", t.count(), t.count_kind(kFace),
                             t.count_kind(kEdge), c.platelet.jitter_enabled ? fmt::format("{} um", c.platelet.jitter) : "off");
    std::cout << fmt::format("samples FF/EF/EE/FW/EW: {}/{}/{}/{}/{}; grid {}..{} um step {} um\n", opt.samples[0],
                             opt.samples[1], opt.samples[2], opt.samples[3], opt.samples[4], opt.s_lo, opt.s_hi, opt.ds);
    if (diagnostic)
      std::cout << fmt::format("diagnostic: moving platelet {}{}\n", moving_seed >= 0 ? fmt::format("jittered with seed {} ", moving_seed) : "",
                               moving_flip ? "upside down" : "");
    const calib::Sums sums = calib::compute_sums(t, c.law_shape, opt, diagnostic ? &tb : nullptr);
    const auto t1 = clock::now();
    std::cout << fmt::format("pair sums: {:.2f} s\n", std::chrono::duration<double>(t1 - t0).count());

    std::string report;
    for (const auto& tg : all) {
      const auto ta = clock::now();
      const calib::CaseResult r = calib::fit_case(sums, tg);
      const double fit_s = std::chrono::duration<double>(clock::now() - ta).count();
      std::string prov = "claydem calibrate";
      if (!case_file.empty()) prov += " " + case_file;
      if (moving_seed >= 0) prov += fmt::format(" --moving-seed {}", moving_seed);
      if (moving_flip) prov += " --moving-flip";
      prov += targets_file.empty() ? " --targets " + tg.name : " --targets-file " + targets_file;
      const std::string frag = calib::fragment_toml(r, t, opt, prov);
      write_file_atomic((std::filesystem::path(out) / (tg.name + ".toml")).string(), frag);
      if (!fragment_dir.empty()) write_file_atomic((std::filesystem::path(fragment_dir) / (tg.name + ".toml")).string(), frag);
      const std::string curves = (std::filesystem::path(out) / ("curves_" + tg.name + ".csv")).string();
      const std::string summary = (std::filesystem::path(out) / ("summary_" + tg.name + ".csv")).string();
      calib::write_curves_csv(curves, sums, r);
      calib::write_summary_csv(summary, r);
      std::string table = calib::result_table(r) + fmt::format("fit: {:.2f} s\n", fit_s);
      if (shear) {
        for (double load : shear_loads) {
          calib::ShearOptions so;
          so.load = load;
          so.steps = shear_steps;
          const auto ts = clock::now();
          const calib::ShearResult sh = calib::shear_scene(t, r.law(), so);
          table += fmt::format("shear (FF, load {} nN, {} um in {} steps, {} rotations): mu mean {:.4f}, mu peak {:.4f} ({:.1f} s)\n",
                               load, so.distance, so.steps, so.angles.size(), sh.mu_mean, sh.mu_peak,
                               std::chrono::duration<double>(clock::now() - ts).count());
          std::ofstream f((std::filesystem::path(out) / fmt::format("shear_{}_{}nN.csv", tg.name, load)).string());
          f << "angle_rad,x_um,s_um,Ft_nN\n";
          for (const auto& p : sh.paths)
            for (size_t i = 0; i < p.x.size(); ++i) f << fmt::format("{},{:.6g},{:.9g},{:.9g}\n", p.angle, p.x[i], p.s[i], p.Ft[i]);
        }
      }
      std::cout << table << std::flush;
      report += table + "\n";
      if (!no_plot) {
        const std::string png = (std::filesystem::path(out) / ("calibration_" + tg.name + ".png")).string();
        const std::string script = std::string(CLAYDEM_SOURCE_DIR) + "/scripts/plot_calibration.py";
        // CLAYDEM_PYTHON, else the system python (which has matplotlib on Debian), else python3 on PATH.
        const char* py_env = std::getenv("CLAYDEM_PYTHON");
        const std::string py = py_env ? py_env : (std::filesystem::exists("/usr/bin/python3") ? "/usr/bin/python3" : "python3");
        const std::string cmdline = fmt::format("'{}' '{}' '{}' '{}' '{}'", py, script, curves, summary, png);
        if (std::system(cmdline.c_str()) == 0)
          std::cout << "plot: " << png << "\n";
        else
          std::cout << "plot: failed (" << cmdline << "); the CSVs are written\n";
      }
    }
    write_file_atomic((std::filesystem::path(out) / "report.txt").string(), report);
    std::cout << fmt::format("total: {:.2f} s; outputs in {}\n",
                             std::chrono::duration<double>(clock::now() - t0).count(), out);
  });
}

}  // namespace claydem
