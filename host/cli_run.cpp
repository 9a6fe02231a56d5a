#include <iostream>

#include "commands.hpp"
#include "simulation.hpp"

namespace claydem {

void add_run_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("run", "Run a case (no CASE: the embedded demo, a few dozen platelets settling)");
  static std::string case_file, out, backend = "auto";
  static int threads = 0;
  static std::vector<std::string> sets;
  cmd->add_option("case", case_file, "Case file (TOML)");
  cmd->add_option("--out", out, "Run directory (default runs/<case name>)");
  cmd->add_option("--threads", threads, "CPU threads (default: all)");
  cmd->add_option("--backend", backend, "cpu, cuda or auto")->check(CLI::IsMember({"cpu", "cuda", "auto"}));
  cmd->add_option("--set", sets, "Override a case key, e.g. --set scene.platelets=20 (repeatable)");
  cmd->callback([] {
    Case c = case_file.empty() ? read_case_string(demo_case_text(), "<embedded demo case>", sets)
                               : read_case_file(case_file, sets);
    RunOptions o;
    o.out_dir = out;
    o.threads = threads;
    o.backend = backend;
    Simulation sim(std::move(c), o);
    sim.open_output();
    sim.run();
    std::cout << "claydem: outputs in " << sim.out_dir() << "/ (series.csv, series.h5, snapshot_*.h5, case.resolved.toml)\n";
  });
}

}  // namespace claydem
