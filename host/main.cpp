// claydem: GPU-accelerated DEM of clay platelets. See README.md.
#include <iostream>

#include "build_info.hpp"
#include "case_reader.hpp"
#include "commands.hpp"
#include "run_log.hpp"
#include "scene.hpp"

int main(int argc, char** argv) {
  CLI::App app{"claydem: discrete element simulation of kaolinite platelets (rigid sphere clumps)"};
  app.set_version_flag("--version", claydem::build_summary());
  app.require_subcommand(1);
  claydem::add_run_command(app);
  claydem::add_platelet_command(app);
  claydem::add_calibrate_command(app);
  claydem::add_analyze_command(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const claydem::CaseError& e) {
    claydem::log_error(std::string("claydem: error: ") + e.what());  // also into run.log when a run had opened it
    return 2;
  } catch (const claydem::SceneError& e) {
    claydem::log_error(std::string("claydem: error: ") + e.what());
    return 2;
  } catch (const std::exception& e) {
    claydem::log_error(std::string("claydem: error: ") + e.what());
    return 1;
  }
  return 0;
}
