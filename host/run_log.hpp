// The run's log: everything `claydem run` prints goes to the screen and, once the run directory exists, to
// RUN_DIR/run.log with a time stamp and a level (info, warning, error). Built on spdlog. The driver keeps
// printing to std::cout: capture_stdout() routes std::cout's lines through the logger (a line that says
// "WARNING" or starts with "warning" is logged as a warning), so no print site needs to know about the log.
#pragma once
#include <string>

namespace claydem {

// Routes std::cout through the logger (idempotent). Lines printed before open_run_log are kept and written
// into the log file when it opens.
void capture_stdout();
// Adds the file RUN_DIR/run.log (appended to, so a resumed run continues its log).
void open_run_log(const std::string& path);
// Restores std::cout and closes the log file (flushing both).
void close_run_log();

void log_info(const std::string& line);
void log_warning(const std::string& line);
void log_error(const std::string& line);  // also to stderr

}  // namespace claydem
