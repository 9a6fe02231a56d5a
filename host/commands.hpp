// Each sub-command of the claydem executable registers itself here (one file per command: host/cli_*.cpp).
#pragma once
#include <CLI/CLI.hpp>

namespace claydem {
void add_run_command(CLI::App& app);
void add_platelet_command(CLI::App& app);
void add_calibrate_command(CLI::App& app);
void add_analyze_command(CLI::App& app);
}  // namespace claydem
