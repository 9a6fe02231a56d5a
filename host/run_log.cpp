#include "run_log.hpp"

#include <cstdio>
#include <iostream>
#include <memory>
#include <mutex>
#include <streambuf>
#include <vector>

#include <spdlog/sinks/basic_file_sink.h>
#include <spdlog/sinks/stdout_sinks.h>
#include <spdlog/spdlog.h>

namespace claydem {

namespace {

struct RunLog {
  std::shared_ptr<spdlog::logger> screen;  // stdout, the message alone (what the user always saw)
  std::shared_ptr<spdlog::logger> errors;  // stderr, the message alone
  std::shared_ptr<spdlog::sinks::basic_file_sink_mt> file;
  std::vector<std::pair<spdlog::level::level_enum, std::string>> backlog;  // lines before the file opened
  std::streambuf* saved_cout = nullptr;
  std::mutex mutex;
};

RunLog& state() {
  static RunLog s;
  return s;
}

void emit(spdlog::level::level_enum level, const std::string& line, bool to_stderr) {
  RunLog& s = state();
  std::lock_guard<std::mutex> lock(s.mutex);
  if (!s.screen) {
    s.screen = std::make_shared<spdlog::logger>("claydem", std::make_shared<spdlog::sinks::stdout_sink_mt>());
    s.screen->set_pattern("%v");
    s.errors = std::make_shared<spdlog::logger>("claydem_err", std::make_shared<spdlog::sinks::stderr_sink_mt>());
    s.errors->set_pattern("%v");
  }
  (to_stderr ? s.errors : s.screen)->log(level, line);
  (to_stderr ? s.errors : s.screen)->flush();
  if (s.file) {
    s.file->log(spdlog::details::log_msg("claydem", level, line));
    s.file->flush();
  } else {
    s.backlog.emplace_back(level, line);
  }
}

spdlog::level::level_enum level_of(const std::string& line) {
  if (line.find("WARNING") != std::string::npos || line.rfind("warning", 0) == 0) return spdlog::level::warn;
  if (line.find("error:") != std::string::npos) return spdlog::level::err;
  return spdlog::level::info;
}

// std::cout's buffer while captured: collects characters up to a newline and logs the line.
class LineBuffer : public std::streambuf {
 protected:
  int_type overflow(int_type c) override {
    if (c == traits_type::eof()) return traits_type::not_eof(c);
    if (c == '\n') {
      emit(level_of(line_), line_, false);
      line_.clear();
    } else {
      line_.push_back(static_cast<char>(c));
    }
    return c;
  }
  int sync() override { return 0; }  // a line is written when it ends

 private:
  std::string line_;
};

LineBuffer& line_buffer() {
  static LineBuffer b;
  return b;
}

}  // namespace

void capture_stdout() {
  RunLog& s = state();
  if (s.saved_cout) return;
  s.saved_cout = std::cout.rdbuf(&line_buffer());
}

void open_run_log(const std::string& path) {
  RunLog& s = state();
  std::lock_guard<std::mutex> lock(s.mutex);
  s.file = std::make_shared<spdlog::sinks::basic_file_sink_mt>(path, false);
  s.file->set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%l] %v");
  for (const auto& [level, line] : s.backlog) s.file->log(spdlog::details::log_msg("claydem", level, line));
  s.backlog.clear();
  s.file->flush();
}

void close_run_log() {
  RunLog& s = state();
  std::cout.flush();
  if (s.saved_cout) {
    std::cout.rdbuf(s.saved_cout);
    s.saved_cout = nullptr;
  }
  std::lock_guard<std::mutex> lock(s.mutex);
  if (s.file) s.file->flush();
  s.file.reset();
  s.backlog.clear();
}

void log_info(const std::string& line) { emit(spdlog::level::info, line, false); }
void log_warning(const std::string& line) { emit(spdlog::level::warn, line, false); }
void log_error(const std::string& line) { emit(spdlog::level::err, line, true); }

}  // namespace claydem
