#include <iostream>

#include "build_info.hpp"
#include "case_reader.hpp"
#include "checkpoint.hpp"
#include "commands.hpp"
#include "run_log.hpp"
#include "simulation.hpp"

namespace claydem {

void add_run_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("run", "Run a case (no CASE: the embedded demo, a few dozen platelets settling). Exit "
                                        "codes: 0 done, 1 error (I/O, refused checkpoint), 2 bad input, 3 the run "
                                        "diverged (no checkpoint of it written), 75 stopped cleanly, resumable");
  static std::string case_file, out, backend, resume, from;
  static int threads = 0;
  static double max_hours = 0;
  static std::vector<std::string> sets;
  cmd->add_option("case", case_file, "Case file (TOML)");
  cmd->add_option("--out", out, "Run directory (default runs/<case name>)");
  cmd->add_option("--resume", resume,
                  "Continue the run in this directory from its checkpoint (give the same CASE and --set options)");
  cmd->add_option("--from", from,
                  "Start from a state of another run: RUN_DIR[:POINT] (POINT: a stage or target end as named in its "
                  "stages.csv, e.g. settle or load@0.8kPa; default: its checkpoint), or a .ckp restart point or "
                  "snapshot .h5 file. Same as --set scene.source=run --set scene.from=... --set scene.from_point=...");
  cmd->add_option("--max-hours", max_hours,
                  "Stop cleanly (checkpoint, exit code 75) before this many hours of wall-clock time")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--threads", threads, "CPU threads (default: all; keep it fixed across a resume for bitwise identity)");
  cmd->add_option("--backend", backend, "Sets backend.name: one of " + backend_name_list() + " (default: the case's, auto)")
      ->check(CLI::IsMember(backend_names()));
  cmd->add_option("--set", sets, "Override a case key, e.g. --set scene.platelets=20 (repeatable)");
  cmd->callback([] {
    if (!from.empty()) {
      // RUN_DIR:POINT, split at the last ':' when what follows names no path.
      std::string dir = from, point;
      const auto colon = from.rfind(':');
      if (colon != std::string::npos && from.find('/', colon) == std::string::npos) {
        dir = from.substr(0, colon);
        point = from.substr(colon + 1);
      }
      auto quoted = [](const std::string& v) {
        std::string q = "\"";
        for (char ch : v) q += ch == '"' || ch == '\\' ? std::string("\\") + ch : std::string(1, ch);
        return q + "\"";
      };
      sets.push_back("scene.source=\"run\"");
      sets.push_back("scene.from=" + quoted(dir));
      if (!point.empty()) sets.push_back("scene.from_point=" + quoted(point));
    }
    Case c = case_file.empty() ? read_case_string(demo_case_text(), "<embedded demo case>", sets)
                               : read_case_file(case_file, sets);
    // A case may declare no stages (calibration, analysis); a run of one would do nothing and say nothing.
    if (c.stages.empty())
      throw CaseError(c.file + ": declares no [[stages]], so `claydem run` has nothing to run (docs/EXPERIMENT.md)");
    RunOptions o;
    o.out_dir = out;
    o.threads = threads;
    o.backend = backend;
    o.resume_dir = resume;
    o.max_hours = max_hours;
    capture_stdout();  // every line from here on also goes into RUN_DIR/run.log
    Simulation sim(std::move(c), o);
    sim.open_output();
    open_run_log(sim.out_dir() + "/run.log");
    std::cout << "claydem: build and backend: " << run_provenance(sim.backend(), threads) << "\n";
    for (const auto& e : sim.config().backend_environment)  // also in case.resolved.toml, backend.environment
      std::cout << "claydem: environment override: " << e << "\n";
    install_stop_handlers();
    try {
      sim.run();
    } catch (const DivergenceError& e) {
      std::cout << std::flush;
      log_error(std::string("claydem: error: ") + e.what());  // screen (stderr) and run.log
      close_run_log();
      std::exit(kExitDiverged);
    }
    if (sim.stopped()) {
      std::cout << "claydem: stopped cleanly with a checkpoint; continue with: claydem run "
                << (case_file.empty() ? std::string() : case_file + " ") << "--resume " << sim.out_dir() << "\n";
      close_run_log();
      std::exit(75);  // EX_TEMPFAIL: not finished, resumable
    }
    std::cout << "claydem: outputs in " << sim.out_dir()
              << "/ (series.csv, series.h5, stages.csv, fidelity.txt, checkpoint.bin, snapshot_*.h5, run.xdmf, "
                 "case.resolved.toml, run.log)\n";
    close_run_log();
  });
}

}  // namespace claydem
