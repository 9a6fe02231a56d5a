#include "analysis/analysis_io.hpp"

#include <hdf5.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <toml++/toml.h>

#include "case.hpp"
#include "case_reader.hpp"
#include "config_io.hpp"

namespace claydem {

namespace fs = std::filesystem;

namespace {

struct H5 {
  hid_t id;
  herr_t (*close)(hid_t);
  H5(hid_t i, herr_t (*c)(hid_t)) : id(i), close(c) {}
  ~H5() {
    if (id >= 0) close(id);
  }
  H5(const H5&) = delete;
  H5& operator=(const H5&) = delete;
  operator hid_t() const { return id; }
};

void h5check(herr_t e, const std::string& what) {
  if (e < 0) throw std::runtime_error("HDF5: " + what);
}

template <class T>
void h5write(hid_t loc, const std::string& name, hid_t type, const std::vector<T>& v, hsize_t cols) {
  hsize_t dims[2] = {cols ? v.size() / cols : 0, cols};
  H5 space(H5Screate_simple(cols == 1 ? 1 : 2, dims, nullptr), H5Sclose);
  H5 ds(H5Dcreate2(loc, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose);
  if (ds.id < 0) throw std::runtime_error("HDF5: create " + name);
  if (!v.empty()) h5check(H5Dwrite(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()), "write " + name);
}

template <class T>
std::vector<T> h5read(hid_t loc, const std::string& name, hid_t type) {
  H5 ds(H5Dopen2(loc, name.c_str(), H5P_DEFAULT), H5Dclose);
  if (ds.id < 0) throw std::runtime_error("HDF5: no dataset " + name);
  H5 space(H5Dget_space(ds), H5Sclose);
  std::vector<T> out(H5Sget_simple_extent_npoints(space));
  if (!out.empty()) h5check(H5Dread(ds, type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()), "read " + name);
  return out;
}

std::string json_num(double v) {
  if (!std::isfinite(v)) return "null";
  return fmt::format("{:.10g}", v);
}



double series_value(const RunInputs& in, size_t row, const std::string& col) {
  for (size_t c = 0; c < in.series_columns.size(); ++c)
    if (in.series_columns[c] == col && c < in.series_rows[row].size()) return in.series_rows[row][c];
  return NAN;
}

}  // namespace

PlateletTemplate read_template_h5(const std::string& path) {
  H5 file(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (file.id < 0) throw std::runtime_error(path + ": cannot open template");
  PlateletTemplate t;
  const auto off = h5read<double>(file, "offset", H5T_NATIVE_DOUBLE);
  t.radius = h5read<double>(file, "radius", H5T_NATIVE_DOUBLE);
  const auto kind = h5read<int>(file, "kind", H5T_NATIVE_INT);
  // Files of runs with template variants hold them one after the other (attribute "variants").
  int variants = 1;
  if (H5Aexists(file, "variants") > 0) {
    H5 a(H5Aopen(file, "variants", H5P_DEFAULT), H5Aclose);
    h5check(H5Aread(a, H5T_NATIVE_INT, &variants), "variants");
  }
  const size_t nt = t.radius.size();
  if (variants < 1 || off.size() != 3 * nt * variants || kind.size() != nt)
    throw std::runtime_error(path + ": offset (" + std::to_string(off.size() / 3) + " rows), radius (" +
                             std::to_string(nt) + ") and kind disagree for " + std::to_string(variants) + " variants");
  t.variants = variants;
  for (size_t k = 0; k < nt * variants; ++k) {
    t.offset.push_back({off[3 * k], off[3 * k + 1], off[3 * k + 2]});
    t.bounding_radius = std::max(t.bounding_radius, norm(t.offset.back()) + t.radius[k % nt]);
  }
  for (size_t k = 0; k < nt; ++k) {
    t.kind.push_back(static_cast<unsigned char>(kind[k]));
    t.max_radius = std::max(t.max_radius, t.radius[k]);
  }
  if (H5Aexists(file, "thickness_um") > 0) {
    H5 a(H5Aopen(file, "thickness_um", H5P_DEFAULT), H5Aclose);
    h5check(H5Aread(a, H5T_NATIVE_DOUBLE, &t.thickness), "thickness_um");
  }
  // Mass and principal moments as the run had them (speed.density_scale included), so that a template.h5
  // read back as a case's template_file is the same rigid body.
  if (H5Aexists(file, "mass_pg") > 0) {
    H5 a(H5Aopen(file, "mass_pg", H5P_DEFAULT), H5Aclose);
    h5check(H5Aread(a, H5T_NATIVE_DOUBLE, &t.mass), "mass_pg");
  }
  if (H5Lexists(file, "inertia", H5P_DEFAULT) > 0) {
    const auto I = h5read<double>(file, "inertia", H5T_NATIVE_DOUBLE);
    if (I.size() != 3) throw std::runtime_error(path + ": inertia must hold 3 principal moments");
    t.inertia = {I[0], I[1], I[2]};
  }
  t.inertia_source = "template.h5";
  t.unjittered.assign(t.offset.begin(), t.offset.begin() + static_cast<long>(nt));
  t.perimeter.assign(nt, 0);
  return t;
}

namespace {

// The number of jittered variants a run's template.csv says the run had (its "# variant 0 of N" line), 1 if none.
int template_csv_variants(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  while (std::getline(in, line) && !line.empty() && line[0] == '#') {
    int v = 0, n = 0;
    if (std::sscanf(line.c_str(), "# variant %d of %d", &v, &n) == 2 && n > 1) return n;
  }
  return 1;
}

}  // namespace

// A run directory kept without template.h5 (scripts/keep_run.sh drops it): template.csv holds variant 0 only, but
// platelet i of a run with N jittered variants is variant i % N. Analysing every platelet as variant 0 moves its
// spheres by up to the jitter (it showed as overlaps of -0.01 um), so the variants are rebuilt from the run's
// case.resolved.toml and checked against the CSV's variant 0; failing that, a clear error instead of a wrong answer.
PlateletTemplate run_template_from_csv(const std::string& dir) {
  const std::string csv = dir + "/template.csv", resolved = dir + "/case.resolved.toml";
  PlateletTemplate t = read_template_csv(csv);
  const int variants = template_csv_variants(csv);
  if (variants == 1) return t;
  const std::string why = fmt::format("{}: holds variant 0 of {} jittered variants and {}/template.h5 (all of them) is "
                                      "missing; ", csv, variants, dir);
  if (!fs::exists(resolved)) throw std::runtime_error(why + "no case.resolved.toml to rebuild them from");
  PlateletTemplate full;
  try {
    full = make_template(read_case_file(resolved));
  } catch (const std::exception& e) {
    throw std::runtime_error(why + "rebuilding them from " + resolved + " failed: " + e.what());
  }
  bool same = full.variants == variants && full.count() == t.count();
  for (int k = 0; same && k < t.count(); ++k)
    same = norm(full.offset[k] - t.offset[k]) <= 1e-12 && full.radius[k] == t.radius[k] && full.kind[k] == t.kind[k];
  if (!same)
    throw std::runtime_error(why + "the template rebuilt from " + resolved + " is not the one the CSV holds " +
                             "(another build's generator?); restore template.h5");
  return full;
}

RunInputs load_run_inputs(const std::string& dir) {
  RunInputs in;
  in.dir = dir;
  if (fs::exists(dir + "/template.h5")) in.tmpl = read_template_h5(dir + "/template.h5");
  else if (fs::exists(dir + "/template.csv")) in.tmpl = run_template_from_csv(dir);
  else throw std::runtime_error(dir + ": no template.h5 or template.csv (is this a claydem run directory?)");
  if (in.tmpl.bounding_radius <= 0)
    for (int k = 0; k < in.tmpl.count(); ++k)
      in.tmpl.bounding_radius = std::max(in.tmpl.bounding_radius, norm(in.tmpl.offset[k]) + in.tmpl.radius[k]);
  const std::string resolved = dir + "/case.resolved.toml";
  if (fs::exists(resolved)) {
    toml::table root;
    try {
      root = toml::parse_file(resolved);
    } catch (const toml::parse_error& e) {
      throw CaseError(resolved + ": " + std::string(e.description()));
    }
    CaseReader r(root, resolved);
    AnalysisConfig a;
    read_analysis_section(r, a);
    const double cutoff = r.number("law.cutoff", 0.010, 0.0, 0.2, "um (surface separation)", true);
    in.options = analysis_options(a, cutoff);
    const double d = r.number("platelet.diameter", 1.0, 0.05, 20.0, "um", true);
    const double th = r.number("platelet.thickness", 0.04, 0.001, 1.0, "um", true);
    in.prism_volume = hexagon_prism_volume(d, th);
    if (in.tmpl.thickness <= 0) in.tmpl.thickness = th;
  }
  std::ifstream sc(dir + "/series.csv");
  std::string line;
  bool header = true;
  while (std::getline(sc, line)) {
    if (line.empty() || line[0] == '#') continue;
    std::stringstream ss(line);
    std::string cell;
    std::vector<std::string> cells;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (header) {
      in.series_columns = cells;
      header = false;
      continue;
    }
    std::vector<double> row;
    for (const auto& c : cells) row.push_back(std::strtod(c.c_str(), nullptr));
    in.series_rows.push_back(row);
  }
  return in;
}

std::vector<std::string> list_snapshots(const std::string& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.rfind("snapshot_", 0) == 0 && e.path().extension() == ".h5") out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

void write_analysis_files(const std::string& out_dir, const std::string& stem, const Snapshot& snap,
                          const PlateletTemplate& t, const AnalysisOptions& o, const AnalysisResult& r,
                          const WriteOptions& w) {
  fs::create_directories(out_dir);
  const std::string base = out_dir + "/" + stem;
  const PlateletState& s = snap.state;
  const int n = s.count();
  {
    std::string c = "a,b,class,pairs,ff,ef_a,ef_b,ee,angle_deg,min_gap_um,ff_separation_um,cohesive\n";
    for (const auto& k : r.contacts)
      c += fmt::format("{},{},{},{},{},{},{},{},{:.4f},{:.6g},{},{}\n", s.id[k.a], s.id[k.b], contact_class_name(k.cls),
                       k.pairs, k.ff, k.edge_a, k.edge_b, k.ee, k.angle_deg, k.min_gap,
                       k.cls == kContactFF ? fmt::format("{:.6g}", k.ff_separation) : std::string(), k.cohesive ? 1 : 0);
    write_file_atomic(base + ".contacts.csv", c);
  }
  {
    std::string c = "platelet,wall,wall_name,class,pairs,face,edge,angle_deg,min_gap_um\n";
    for (const auto& k : r.wall_contacts)
      c += fmt::format("{},{},{},{},{},{},{},{:.4f},{:.6g}\n", s.id[k.platelet], k.wall,
                       k.wall < static_cast<int>(snap.walls.size()) ? snap.walls[k.wall].name : std::string(),
                       contact_class_name(k.cls), k.pairs, k.face, k.edge, k.angle_deg, k.min_gap);
    write_file_atomic(base + ".wall_contacts.csv", c);
  }
  {
    std::string c = "index,id,x,y,z,nx,ny,nz,stack,stack_size,contacts,wall_contacts\n";
    for (int i = 0; i < n; ++i) {
      const Vec3 nr = body_normal(s.quat[i]);
      const int st = r.stack_id[i];
      c += fmt::format("{},{},{:.7g},{:.7g},{:.7g},{:.6f},{:.6f},{:.6f},{},{},{},{}\n", i, s.id[i], s.pos[i].x, s.pos[i].y,
                       s.pos[i].z, nr.x, nr.y, nr.z, st, st >= 0 ? r.stack_size[st] : 1, r.degree[i], r.wall_degree[i]);
    }
    write_file_atomic(base + ".platelets.csv", c);
  }
  {
    std::string c = "L,N_eq,N_ge\n";
    for (size_t k = 0; k < r.fractal.sizes.size(); ++k)
      c += fmt::format("{},{},{}\n", r.fractal.sizes[k], r.fractal.count_eq[k], r.fractal.count_ge[k]);
    write_file_atomic(base + ".stack_sizes.csv", c);
  }
  // FF separation histogram from 0 to past the largest separation.
  std::vector<long long> hist;
  double hmax = o.cutoff;
  for (double v : r.ff_separations) hmax = std::max(hmax, v);
  const int nb = std::max(1, static_cast<int>(std::ceil(hmax / w.histogram_bin)));
  hist.assign(nb, 0);
  long long below = 0;
  for (double v : r.ff_separations) {
    if (v < 0) { ++below; continue; }
    ++hist[std::min(nb - 1, static_cast<int>(v / w.histogram_bin))];
  }
  {
    const FractalFit& f = r.fractal;
    int largest = 0;
    for (int v : r.stack_size) largest = std::max(largest, v);
    // Built with nlohmann::json (strings escaped, non-finite numbers written as null, never 0).
    using json = nlohmann::ordered_json;
    auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
    auto nums = [&](const auto& v) {
      json a = json::array();
      for (const auto& x : v) a.push_back(num(static_cast<double>(x)));
      return a;
    };
    json j;
    j["snapshot"] = stem;
    j["step"] = snap.step;
    j["time_us"] = num(snap.time);
    j["stage"] = snap.stage;
    j["platelets"] = n;
    j["options"] = {{"cutoff_um", num(o.cutoff)},
                    {"parallel_tolerance_deg", num(o.parallel_tolerance_deg)},
                    {"cohesive_separation_um", num(o.cohesive_separation)},
                    {"ff_separation", ff_separation_name(o.ff_separation)},
                    {"fit_min_size", o.fit_min_size},
                    {"fit_max_size", o.fit_max_size > 0 ? json(o.fit_max_size) : json(nullptr)},
                    {"fit_min_count", o.fit_min_count}};
    json contacts;
    for (int k = 0; k < kNumLawClasses; ++k) contacts[kLawClassNames[k]] = r.count[k];
    contacts["platelet_platelet"] = r.contacts.size();
    contacts["platelet_wall"] = r.wall_contacts.size();
    contacts["cohesive_FF"] = r.cohesive_ff;
    j["contacts"] = contacts;
    j["stacks"] = r.stacks;
    j["free_platelets"] = r.free_platelets;
    j["bodies"] = r.bodies;
    j["largest_stack"] = largest;
    j["coordination"] = num(r.coordination);
    j["coordination_with_walls"] = num(r.coordination_with_walls);
    j["body_contacts"] = r.body_contacts;
    j["body_coordination"] = num(r.body_coordination);
    j["stack_size_distribution"] = {{"L", nums(f.sizes)}, {"N_eq", nums(f.count_eq)}, {"N_ge", nums(f.count_ge)}};
    // No fit: D and its statistics null, never 0. range_*: the range asked for; L_lo/L_hi: the sizes used.
    auto size_or_null = [&](int v) { return f.has_fit() ? json(v) : json(nullptr); };
    j["fractal_fit"] = {{"D", num(f.D)},
                        {"D_stderr", num(f.D_stderr)},
                        {"log10_N1", num(f.intercept)},
                        {"r2", num(f.r2)},
                        {"L_lo", size_or_null(f.fit_lo)},
                        {"L_hi", size_or_null(f.fit_hi)},
                        {"points", f.points},
                        {"range_L_min", f.range_lo},
                        {"range_L_max", f.range_hi > 0 ? json(f.range_hi) : json(nullptr)},
                        {"range_min_count", f.min_count},
                        {"text", describe_fit(f)}};
    j["ff_separation_histogram"] = {{"bin_um", num(w.histogram_bin)}, {"counts", nums(hist)}, {"below_zero", below}};
    j["analysis_seconds"] = num(r.seconds);
    write_file_atomic(base + ".json", j.dump(2) + "\n");
  }
  // ParaView: HDF5 + XDMF. Platelets as points (normal vector, stack id); spheres optional.
  const std::string h5path = base + ".h5";
  const long long ns = w.spheres ? 1LL * n * t.count() : 0;
  {
    H5 file(H5Fcreate(h5path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
    if (file.id < 0) throw std::runtime_error(h5path + ": cannot create");
    H5 g(H5Gcreate2(file, "platelets", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
    std::vector<double> pos(3 * n), nrm(3 * n);
    std::vector<int> stack(r.stack_id), ssize(n), id(s.id);
    for (int i = 0; i < n; ++i) {
      const Vec3 nr = body_normal(s.quat[i]);
      pos[3 * i] = s.pos[i].x; pos[3 * i + 1] = s.pos[i].y; pos[3 * i + 2] = s.pos[i].z;
      nrm[3 * i] = nr.x; nrm[3 * i + 1] = nr.y; nrm[3 * i + 2] = nr.z;
      ssize[i] = stack[i] >= 0 ? r.stack_size[stack[i]] : 1;
    }
    h5write(g, "pos", H5T_NATIVE_DOUBLE, pos, 3);
    h5write(g, "normal", H5T_NATIVE_DOUBLE, nrm, 3);
    h5write(g, "stack", H5T_NATIVE_INT, stack, 1);
    h5write(g, "stack_size", H5T_NATIVE_INT, ssize, 1);
    h5write(g, "contacts", H5T_NATIVE_INT, r.degree, 1);
    h5write(g, "id", H5T_NATIVE_INT, id, 1);
    if (ns > 0) {
      H5 gs(H5Gcreate2(file, "spheres", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
      std::vector<float> sp(3 * ns), rad(ns);
      std::vector<int> plat(ns), kind(ns), sst(ns);
      for (int i = 0; i < n; ++i) {
        const Mat3 rm = rotation_matrix(s.quat[i]);
        for (int k = 0; k < t.count(); ++k) {
          const long long q = 1LL * i * t.count() + k;
          const Vec3 x = s.pos[i] + rm * t.offsets_of_platelet(s.id[i])[k];
          sp[3 * q] = static_cast<float>(x.x); sp[3 * q + 1] = static_cast<float>(x.y); sp[3 * q + 2] = static_cast<float>(x.z);
          rad[q] = static_cast<float>(t.radius[k]);
          plat[q] = s.id[i];
          kind[q] = t.kind[k];
          sst[q] = r.stack_id[i];
        }
      }
      h5write(gs, "pos", H5T_NATIVE_FLOAT, sp, 3);
      h5write(gs, "radius", H5T_NATIVE_FLOAT, rad, 1);
      h5write(gs, "platelet", H5T_NATIVE_INT, plat, 1);
      h5write(gs, "kind", H5T_NATIVE_INT, kind, 1);
      h5write(gs, "stack", H5T_NATIVE_INT, sst, 1);
    }
  }
  {
    const std::string h5name = fs::path(h5path).filename().string();
    auto attr = [&](const std::string& name, const std::string& type, long long count, int comps, const std::string& path,
                    const std::string& num, int prec) {
      return fmt::format("      <Attribute Name=\"{}\" AttributeType=\"{}\" Center=\"Node\">\n"
                         "        <DataItem Dimensions=\"{}{}\" NumberType=\"{}\" Precision=\"{}\" Format=\"HDF\">{}:{}</DataItem>\n"
                         "      </Attribute>\n",
                         name, type, count, comps > 1 ? fmt::format(" {}", comps) : std::string(), num, prec, h5name, path);
    };
    auto grid = [&](const std::string& name, long long count, const std::string& group, int prec) {
      return fmt::format("    <Grid Name=\"{}\" GridType=\"Uniform\">\n"
                         "      <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"{}\"/>\n"
                         "      <Geometry GeometryType=\"XYZ\">\n"
                         "        <DataItem Dimensions=\"{} 3\" NumberType=\"Float\" Precision=\"{}\" Format=\"HDF\">{}:/{}/pos</DataItem>\n"
                         "      </Geometry>\n",
                         name, count, count, prec, h5name, group);
    };
    std::string x = "<?xml version=\"1.0\" ?>\n<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n<Xdmf Version=\"3.0\">\n  <Domain>\n";
    x += grid("platelets", n, "platelets", 8);
    x += attr("normal", "Vector", n, 3, "/platelets/normal", "Float", 8);
    x += attr("stack", "Scalar", n, 1, "/platelets/stack", "Int", 4);
    x += attr("stack_size", "Scalar", n, 1, "/platelets/stack_size", "Int", 4);
    x += attr("contacts", "Scalar", n, 1, "/platelets/contacts", "Int", 4);
    x += attr("id", "Scalar", n, 1, "/platelets/id", "Int", 4);
    x += "    </Grid>\n";
    if (ns > 0) {
      x += grid("spheres", ns, "spheres", 4);
      x += attr("radius", "Scalar", ns, 1, "/spheres/radius", "Float", 4);
      x += attr("stack", "Scalar", ns, 1, "/spheres/stack", "Int", 4);
      x += attr("platelet", "Scalar", ns, 1, "/spheres/platelet", "Int", 4);
      x += attr("kind", "Scalar", ns, 1, "/spheres/kind", "Int", 4);
      x += "    </Grid>\n";
    }
    x += fmt::format("    <Information Name=\"time_us\" Value=\"{}\"/>\n  </Domain>\n</Xdmf>\n", json_num(snap.time));
    write_file_atomic(base + ".xdmf", x);
  }
}

std::vector<std::string> summary_columns() {
  return {"snapshot", "step", "time_us", "stage", "sigma_v_kPa", "sigma_top_kPa", "sigma_bottom_kPa", "sigma_h_kPa", "K0",
          "void_ratio", "void_ratio_source", "FF", "EF", "EE", "FW", "EW", "platelet_contacts", "wall_contacts",
          "cohesive_FF", "stacks", "free_platelets", "bodies", "largest_stack", "coordination",
          "coordination_with_walls", "body_coordination", "fractal_D", "fractal_D_stderr", "fit_L_lo", "fit_L_hi",
          "mean_ff_separation_um", "analysis_seconds", "ff_separation_definition"};
}

std::vector<std::string> summary_row(const std::string& stem, const Snapshot& snap, const AnalysisResult& r,
                                     const RunInputs& in) {
  double st = NAN, sb = NAN, sh = NAN, k0 = NAN, e = NAN;
  std::string esrc = "none";
  if (!in.series_rows.empty()) {
    // The series row nearest the snapshot's step.
    size_t best = 0;
    double bd = 1e300;
    for (size_t k = 0; k < in.series_rows.size(); ++k) {
      const double d = std::fabs(series_value(in, k, "step") - static_cast<double>(snap.step));
      if (d < bd) { bd = d; best = k; }
    }
    st = series_value(in, best, "sigma_top_kPa");
    sb = series_value(in, best, "sigma_bottom_kPa");
    sh = series_value(in, best, "sigma_h_kPa");
    k0 = series_value(in, best, "K0");
    const double ep = series_value(in, best, "void_ratio_platens"), es = series_value(in, best, "void_ratio_sediment");
    if (std::isfinite(ep) && ep > 0) { e = ep; esrc = "platens"; }
    else if (std::isfinite(es)) { e = es; esrc = "sediment"; }
  }
  const double sv = std::isfinite(st) && std::isfinite(sb) ? 0.5 * (st + sb) : NAN;
  int largest = 0;
  for (int v : r.stack_size) largest = std::max(largest, v);
  double mean_sep = NAN;
  if (!r.ff_separations.empty()) {
    mean_sep = 0;
    for (double v : r.ff_separations) mean_sep += v;
    mean_sep /= r.ff_separations.size();
  }
  auto g = [](double v) { return std::isfinite(v) ? fmt::format("{:.8g}", v) : std::string(); };
  return {stem, std::to_string(snap.step), g(snap.time), snap.stage, g(sv), g(st), g(sb), g(sh), g(k0), g(e), esrc,
          std::to_string(r.count[0]), std::to_string(r.count[1]), std::to_string(r.count[2]), std::to_string(r.count[3]),
          std::to_string(r.count[4]), std::to_string(r.contacts.size()), std::to_string(r.wall_contacts.size()),
          std::to_string(r.cohesive_ff), std::to_string(r.stacks), std::to_string(r.free_platelets),
          std::to_string(r.bodies), std::to_string(largest), g(r.coordination), g(r.coordination_with_walls),
          g(r.body_coordination), g(r.fractal.D), g(r.fractal.D_stderr),
          r.fractal.has_fit() ? std::to_string(r.fractal.fit_lo) : std::string(),
          r.fractal.has_fit() ? std::to_string(r.fractal.fit_hi) : std::string(), g(mean_sep), g(r.seconds),
          ff_separation_name(in.options.ff_separation)};
}

void append_contacts_row(const std::string& csv_path, const Case& c, const PlateletTemplate& t,
                         const PlateletState& s, const std::vector<Wall>& walls, const Box& box, long long step,
                         double time, int stage_index) {
  const AnalysisOptions o = analysis_options(c.analysis, c.law_shape.cutoff);
  const AnalysisResult r = analyze(t, o, s, walls, box);
  const bool fresh = !fs::exists(csv_path);
  std::ofstream out(csv_path, std::ios::app);
  if (!out) throw std::runtime_error(csv_path + ": cannot append");
  if (fresh)
    out << "step,time_us,stage,FF,EF,EE,FW,EW,platelet_contacts,wall_contacts,cohesive_FF,stacks,free_platelets,bodies,"
           "coordination,body_coordination,fractal_D,analysis_seconds\n";
  // No fractal fit: an empty field, never 0.
  out << fmt::format("{},{:.8g},{},{},{},{},{},{},{},{},{},{},{},{},{:.6g},{:.6g},{},{:.4g}\n", step, time, stage_index,
                     r.count[0], r.count[1], r.count[2], r.count[3], r.count[4], r.contacts.size(),
                     r.wall_contacts.size(), r.cohesive_ff, r.stacks, r.free_platelets, r.bodies, r.coordination,
                     r.body_coordination, r.fractal.has_fit() ? fmt::format("{:.6g}", r.fractal.D) : std::string(),
                     r.seconds);
  out.flush();
}

}  // namespace claydem
