#include <fmt/format.h>

#include <iostream>

#include "commands.hpp"
#include "case.hpp"
#include "config_io.hpp"

namespace claydem {

void add_platelet_command(CLI::App& app) {
  auto* cmd = app.add_subcommand("platelet", "Build the platelet template, print its properties, export it");
  static std::string case_file, csv, vtk;
  static std::vector<std::string> sets;
  cmd->add_option("case", case_file, "Case file (default: the embedded demo's [platelet] section)");
  cmd->add_option("--csv", csv, "Write the template as CSV (x,y,z,radius,kind)");
  cmd->add_option("--vtk", vtk, "Write the template as legacy VTK polydata (ParaView)");
  cmd->add_option("--set", sets, "Override a case key, e.g. --set platelet.jitter=0");
  cmd->callback([] {
    Case c = case_file.empty() ? read_case_string(demo_case_text(), "<embedded demo case>", sets)
                               : read_case_file(case_file, sets);
    const PlateletTemplate t = make_template(c);
    Vec3 com{0, 0, 0};
    for (const auto& o : t.offset) com += o;
    com = (1.0 / t.count()) * com;
    std::cout << fmt::format("spheres: {} total, {} face, {} edge\n", t.count(), t.count_kind(kFace), t.count_kind(kEdge))
              << fmt::format("mass: {:.6g} pg (density {} g/cm^3 x prism volume {:.6g} um^3, density_scale {})\n", t.mass,
                             c.platelet.density, hexagon_prism_volume(c.platelet.diameter, c.platelet.thickness),
                             c.speed.density_scale)
              << fmt::format("centre of mass (body frame origin); sphere centroid at ({:.3e}, {:.3e}, {:.3e}) um\n", com.x,
                             com.y, com.z)
              << fmt::format("inertia tensor (principal, body frame, {}): diag({:.6g}, {:.6g}, {:.6g}) pg um^2\n",
                             t.inertia_source, t.inertia.x, t.inertia.y, t.inertia.z)
              << fmt::format("bounding radius {:.4f} um, thickness {:.4f} um\n", t.bounding_radius, t.thickness);
    if (!csv.empty()) { write_template_csv(csv, t); std::cout << "wrote " << csv << "\n"; }
    if (!vtk.empty()) { write_template_vtk(vtk, t); std::cout << "wrote " << vtk << "\n"; }
  });
}

}  // namespace claydem
