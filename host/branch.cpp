#include "branch.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include <fmt/format.h>

#include "case.hpp"
#include "output.hpp"
#include "scene.hpp"

namespace claydem {

namespace fs = std::filesystem;

std::vector<std::string> restart_points(const std::string& run_dir) {
  std::vector<std::pair<long long, std::string>> found;
  const fs::path dir = fs::path(run_dir) / "stage_ends";
  std::error_code ec;
  if (fs::is_directory(dir, ec))
    for (const auto& e : fs::directory_iterator(dir, ec)) {
      if (!e.is_regular_file() || e.path().extension() != ".ckp") continue;
      long long step = 0;
      try {
        step = read_checkpoint(e.path().string()).progress.step;
      } catch (const CheckpointError&) {
        continue;  // a damaged one is not offered
      }
      found.emplace_back(step, e.path().stem().string());
    }
  std::sort(found.begin(), found.end());
  std::vector<std::string> out;
  for (auto& f : found) out.push_back(f.second);
  if (fs::exists(fs::path(run_dir) / "checkpoint.bin")) out.push_back("checkpoint");
  return out;
}

std::string branch_source_file(const std::string& case_file, const std::string& from, const std::string& point) {
  if (from.empty()) throw SceneError(case_file + ": scene.from: missing; source = \"run\" needs a run directory, a restart point (.ckp) or a snapshot (.h5)");
  std::error_code ec;
  if (!fs::exists(from, ec)) throw SceneError(case_file + ": scene.from: " + from + ": no such run directory or file");
  if (!fs::is_directory(from, ec)) {
    if (!point.empty() && point != "checkpoint")
      throw SceneError(case_file + ": scene.from_point = \"" + point + "\" names a restart point of a run directory, but scene.from = " +
                       from + " is a file; give the run directory, or drop from_point");
    return from;
  }
  const std::string p = point.empty() ? "checkpoint" : point;
  const std::string file = p == "checkpoint" ? (fs::path(from) / "checkpoint.bin").string() : stage_end_path(from, p);
  if (fs::exists(file, ec)) return file;
  const auto have = restart_points(from);
  std::string list;
  for (const auto& h : have) list += (list.empty() ? "" : ", ") + ("\"" + h + "\"");
  throw SceneError(case_file + ": scene.from_point = \"" + p + "\": run " + from + " has no such restart point (" + file +
                   "); it has " + (list.empty() ? std::string("none") : list) +
                   " (a stage or target end: its result name, as in stages.csv; \"checkpoint\": where it last stopped)");
}

namespace {

bool same_vec(Vec3 a, Vec3 b) { return a.x == b.x && a.y == b.y && a.z == b.z; }

std::string vec_text(Vec3 v) { return fmt::format("({:.6g}, {:.6g}, {:.6g})", v.x, v.y, v.z); }

// The source's walls must be the ones the case's container declares; only the top platen may have moved (along
// its normal). Returns the source's walls.
void check_walls(const Case& c, const std::string& file, const std::vector<Wall>& declared, const std::vector<Wall>& source) {
  auto names = [](const std::vector<Wall>& ws) {
    std::string s;
    for (const auto& w : ws) s += (s.empty() ? "" : ", ") + w.name;
    return s.empty() ? std::string("none") : s;
  };
  if (declared.size() != source.size())
    throw SceneError(fmt::format("{}: scene.from {}: holds {} walls ({}), the case's scene.container declares {} ({}); give the "
                                 "source run's [scene.container]", c.file, file, source.size(), names(source),
                                 declared.size(), names(declared)));
  for (size_t i = 0; i < declared.size(); ++i) {
    const Wall &d = declared[i], &s = source[i];
    std::string why;
    if (d.name != s.name) why = "name " + s.name + ", the case's " + d.name;
    else if (d.type != s.type) why = "another type";
    else if (!same_vec(d.normal, s.normal)) why = "normal " + vec_text(s.normal) + ", the case's " + vec_text(d.normal);
    else if (d.radius != s.radius) why = fmt::format("radius {} um, the case's {} um", s.radius, d.radius);
    else if (d.name != "top" && !same_vec(d.point, s.point))
      why = "point " + vec_text(s.point) + ", the case's " + vec_text(d.point) + " (only the top platen may have moved)";
    if (!why.empty())
      throw SceneError(fmt::format("{}: scene.from {}: wall #{} ({}) differs from the case's scene.container: {}; give the source "
                                   "run's [scene.container]", c.file, file, i + 1, s.name, why));
  }
}

void check_box(const Case& c, const std::string& file, const Box& declared, const Box& source) {
  bool same = same_vec(declared.lo, source.lo) && same_vec(declared.hi, source.hi);
  for (int a = 0; a < 3; ++a) same = same && declared.periodic[a] == source.periodic[a];
  if (!declared.any_periodic() && !source.any_periodic()) return;
  if (!same)
    throw SceneError(fmt::format("{}: scene.from {}: periodic box lo {} hi {} (periodic {}{}{}) differs from the case's "
                                 "[scene.periodic] lo {} hi {} (periodic {}{}{}); give the source run's box",
                                 c.file, file, vec_text(source.lo), vec_text(source.hi), source.periodic[0] ? "x" : "",
                                 source.periodic[1] ? "y" : "", source.periodic[2] ? "z" : "", vec_text(declared.lo),
                                 vec_text(declared.hi), declared.periodic[0] ? "x" : "", declared.periodic[1] ? "y" : "",
                                 declared.periodic[2] ? "z" : ""));
}

}  // namespace

BranchStart load_branch_scene(const Case& c, std::uint64_t template_hash, Scene& sc) {
  const SceneConfig& s = c.scene;
  BranchStart b;
  b.file = branch_source_file(c.file, s.from, s.from_point);
  std::vector<Wall> walls;
  Box box;
  if (fs::path(b.file).extension() == ".h5") {
    Snapshot snap;
    try {
      snap = read_snapshot_h5(b.file);
    } catch (const std::exception& e) {
      throw SceneError(c.file + ": scene.from: " + e.what());
    }
    sc.state = std::move(snap.state);
    walls = std::move(snap.walls);
    box = snap.box;
    b.step = snap.step;
    b.time = snap.time;
    b.source_case = snap.case_name;
    b.description = fmt::format("snapshot {} of case '{}' (stage {}, step {}, t {:.6g} us)", b.file, snap.case_name,
                                snap.stage, snap.step, snap.time);
  } else {
    Checkpoint ck;
    try {
      ck = read_checkpoint(b.file);
    } catch (const CheckpointError& e) {
      throw SceneError(c.file + ": scene.from: " + e.what());
    }
    if (ck.template_hash != template_hash)
      throw SceneError(fmt::format("{}: scene.from {}: written with another platelet template (hash {:016x}, this case's "
                                   "{:016x}): [platelet], platelet.template_file and speed.density_scale must be the source "
                                   "run's", c.file, b.file, ck.template_hash, template_hash));
    sc.state = std::move(ck.state);
    walls = std::move(ck.walls);
    box = ck.box;
    b.from_checkpoint = true;
    b.step = ck.progress.step;
    b.time = ck.progress.time;
    b.servo = ck.progress.servo;
    b.last_sigma = ck.progress.last_sigma;
    b.source_case = ck.case_name;
    const auto& res = ck.progress.results;
    b.description = fmt::format("{} of case '{}' ({}; step {}, t {:.6g} us)", b.file, ck.case_name,
                                res.empty() ? std::string("before any stage end")
                                            : "after " + std::to_string(res.size()) + " stage/target end(s), the last '" +
                                                  res.back().name + "'",
                                b.step, b.time);
  }
  if (sc.state.count() == 0) throw SceneError(c.file + ": scene.from " + b.file + ": holds no platelets");
  for (int i = 0; i < sc.state.count(); ++i)
    if (!std::isfinite(sc.state.pos[i].x + sc.state.pos[i].y + sc.state.pos[i].z))
      throw SceneError(fmt::format("{}: scene.from {}: platelet {} has a non-finite position", c.file, b.file, sc.state.id[i]));
  sc.state.force.assign(sc.state.count(), {0, 0, 0});
  sc.state.torque.assign(sc.state.count(), {0, 0, 0});
  check_walls(c, b.file, sc.walls, walls);
  check_box(c, b.file, sc.box, box);
  sc.walls = std::move(walls);
  sc.box = box;
  if (box.any_periodic()) sc.box_source = "scene.from " + b.file;
  sc.requested = sc.state.count();
  return b;
}

}  // namespace claydem
