// claydem: GPU-accelerated DEM of clay platelets. See README.md.
#include <iostream>

#include "case_reader.hpp"
#include "commands.hpp"
#include "scene.hpp"

int main(int argc, char** argv) {
  CLI::App app{"claydem: discrete element simulation of kaolinite platelets (rigid sphere clumps)"};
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
    std::cerr << "claydem: error: " << e.what() << "\n";
    return 2;
  } catch (const claydem::SceneError& e) {
    std::cerr << "claydem: error: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "claydem: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
