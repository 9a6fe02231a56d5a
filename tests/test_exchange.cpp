// Configurations exchanged with other codes (issue 16): a template written in an arbitrary frame and poses
// written for that frame put every sphere where the files say after loading (the template is moved into its
// principal frame and the poses with it); claydem's own template.csv + poses read back are the identity;
// kind 0/1 is read; a poses file's box against the case's [scene.periodic] is checked, never silently chosen;
// `claydem analyze --poses` analyses a configuration as read, with no dynamics.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <cstdio>
#include <random>

#include "analysis/analysis.hpp"
#include "analysis/analysis_io.hpp"
#include "case.hpp"
#include "config_io.hpp"
#include "output.hpp"
#include "scene.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;
using ::testing::AllOf;
using ::testing::HasSubstr;

namespace {

// A single-variant template of the generator (the exchange format holds one variant).
PlateletTemplate one_variant_template() {
  TemplateParams p;
  p.variants = 1;
  return make_hexagonal_platelet(p);
}

std::string fmt17(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

// Template CSV of `t` moved by the rigid motion r = c + R(q) b (an "arbitrary frame" of another code).
std::string template_csv_in_frame(const PlateletTemplate& t, Vec3 c, Quat q, bool numeric_kind) {
  std::string s = "# written by another code\nx,y,z,radius,kind\n";
  for (int i = 0; i < t.count(); ++i) {
    const Vec3 r = c + rotate(q, t.offset[i]);
    s += fmt17(r.x) + "," + fmt17(r.y) + "," + fmt17(r.z) + "," + fmt17(t.radius[i]) + "," +
         (numeric_kind ? (t.kind[i] == kFace ? "0" : "1") : (t.kind[i] == kFace ? "face" : "edge")) + "\n";
  }
  return s;
}

// World positions of every sphere, platelet by platelet.
std::vector<Vec3> world_spheres(const PlateletTemplate& t, const PlateletState& s) {
  std::vector<Vec3> w;
  for (int k = 0; k < s.count(); ++k)
    for (int i = 0; i < t.count(); ++i) w.push_back(s.pos[k] + rotate(s.quat[k], t.offsets_of_platelet(s.id[k])[i]));
  return w;
}

double max_distance(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  EXPECT_EQ(a.size(), b.size());
  double m = 0;
  for (size_t i = 0; i < std::min(a.size(), b.size()); ++i) m = std::max(m, norm(a[i] - b[i]));
  return m;
}

std::string file_case(const std::string& tmpl, const std::string& poses, const std::string& extra = "") {
  return "[run]\nname = \"exchange\"\n[platelet]\ntemplate_file = \"" + tmpl + "\"\n" + std::string(kSmallCaseLaw) +
         "[scene]\nsource = \"file\"\nposes_file = \"" + poses + "\"\n" + extra + "[time]\ndt = 1e-4\n";
}

// Poses of n platelets spread over a 6 um periodic cube (overlaps do not matter here).
PlateletState random_poses(int n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  PlateletState s;
  for (int k = 0; k < n; ++k) {
    s.add({6 * u(rng), 6 * u(rng), 6 * u(rng)}, random_quaternion(u(rng), u(rng), u(rng)));
    s.id.back() = 3 * k + 1;
  }
  return s;
}

Box cube6() {
  Box b;
  b.lo = {0, 0, 0};
  b.hi = {6, 6, 6};
  for (auto& p : b.periodic) p = true;
  return b;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

}  // namespace

// The finding: a template in another frame was re-framed while its poses were used as written. Now the
// poses move with it, so every sphere stays where the two files put it (to round-off).
TEST(Exchange, TemplateInAnArbitraryFrameKeepsEverySphereWhereTheFilesSay) {
  TempDir dir("exchange_frame");
  const PlateletTemplate g = one_variant_template();
  // The case (a 180 degree turn about (1,-1,0)/sqrt 2 and an off-centre origin) and a generic turn.
  const Quat frames[2] = {quat_from_axis_angle({M_SQRT1_2, -M_SQRT1_2, 0}, M_PI),
                          normalized(Quat{0.3, -0.5, 0.7, 0.2})};
  const Vec3 origins[2] = {{0.25, -0.4, 0.1}, {-1.5, 2.0, 0.75}};
  for (int f = 0; f < 2; ++f) {
    SCOPED_TRACE("frame " + std::to_string(f));
    write_text(dir.file("t.csv"), template_csv_in_frame(g, origins[f], frames[f], f == 1));
    const PlateletState file_poses = random_poses(12, 7 + f);
    const Box box = cube6();
    write_poses_csv(dir.file("p.csv"), file_poses, &box);
    // The reference: the files as written, read without any change.
    const PlateletTemplate raw = read_template_csv(dir.file("t.csv"));
    const PosesFile raw_poses = read_poses_csv(dir.file("p.csv"));
    const std::vector<Vec3> expected = world_spheres(raw, raw_poses.state);

    const Case c = read_case_string(file_case(dir.file("t.csv"), dir.file("p.csv")), "exchange.toml");
    const PlateletTemplate t = make_template(c);
    const Scene sc = build_scene(c, t);
    EXPECT_TRUE(t.reframed());
    const double err = max_distance(world_spheres(t, sc.state), expected);
    // What the re-framed template with the poses used as written (the former behaviour) would give.
    const double unmoved = max_distance(world_spheres(t, raw_poses.state), expected);
    std::printf("frame %d: largest sphere displacement after loading %.3g um; poses not moved: %.3g um\n", f, err,
                unmoved);
    EXPECT_LE(err, 1e-12);
    EXPECT_GT(unmoved, 0.1);
    // The body frame is the principal frame with the normal along z: the file's normal R(q_f) e_z of each
    // platelet is its body normal, and the face spheres lie in one plane (z spread only from the jitter-free
    // lattice, i.e. none).
    for (int k = 0; k < sc.state.count(); ++k)
      EXPECT_NEAR(std::fabs(dot(body_normal(sc.state.quat[k]), rotate(raw_poses.state.quat[k], rotate(frames[f], {0, 0, 1})))),
                  1.0, 1e-12);
    // The principal moments do not depend on the frame the file was written in.
    PlateletTemplate body = g;
    finalize_external_template(body, t.mass);
    EXPECT_NEAR(t.inertia.z, body.inertia.z, 1e-12 * body.inertia.z);
    EXPECT_NEAR(t.inertia.x + t.inertia.y, body.inertia.x + body.inertia.y, 1e-12 * body.inertia.z);
    // The record says what was done.
    EXPECT_THAT(sc.summary, AllOf(HasSubstr("re-framed"), HasSubstr("x' = x + R(q) c")));
  }
}

// Listed platelets ([[scene.platelet]]) are in the template file's frame too.
TEST(Exchange, ExplicitPlateletsAreCarriedIntoTheBodyFrame) {
  TempDir dir("exchange_explicit");
  const PlateletTemplate g = one_variant_template();
  const Quat qf = normalized(Quat{0.9, 0.1, -0.3, 0.2});
  write_text(dir.file("t.csv"), template_csv_in_frame(g, {0.2, 0.1, -0.3}, qf, false));
  const std::string text = "[run]\nname = \"x\"\n[platelet]\ntemplate_file = \"" + dir.file("t.csv") + "\"\n" +
                           std::string(kSmallCaseLaw) +
                           "[scene]\nsource = \"explicit\"\n[[scene.platelet]]\npos = [1.0, 2.0, 3.0]\n"
                           "quat = [0.5, 0.5, 0.5, 0.5]\nomega = [0.0, 0.0, 0.1]\n[time]\ndt = 1e-4\n";
  const Case c = read_case_string(text, "x.toml");
  const PlateletTemplate t = make_template(c);
  const Scene sc = build_scene(c, t);
  PlateletState listed;
  listed.add({1, 2, 3}, {0.5, 0.5, 0.5, 0.5});
  EXPECT_LE(max_distance(world_spheres(t, sc.state), world_spheres(read_template_csv(dir.file("t.csv")), listed)), 1e-12);
  // omega about z through the file's origin: the centre of mass, off that origin, moves at omega x (x_com - x).
  const Vec3 expected_v = cross({0, 0, 0.1}, sc.state.pos[0] - Vec3{1, 2, 3});
  EXPECT_NEAR(norm(sc.state.vel[0] - expected_v), 0.0, 1e-15);
  EXPECT_GT(norm(expected_v), 1e-3);
}

// What a run writes (template.csv + poses, claydem's writers) read back through a case is the identity: the
// template is kept bit for bit, the poses are used as written, and every sphere is where it was.
TEST(Exchange, ExportThenReimportIsTheIdentity) {
  TempDir dir("exchange_identity");
  const PlateletTemplate g = one_variant_template();
  write_text(dir.file("t.csv"), template_csv_in_frame(g, {0.3, -0.2, 0.5}, normalized(Quat{0.2, 0.4, -0.1, 0.9}), false));
  const Box box = cube6();
  write_poses_csv(dir.file("p.csv"), random_poses(10, 3), &box);
  const Case c1 = read_case_string(file_case(dir.file("t.csv"), dir.file("p.csv")), "first.toml");
  const PlateletTemplate t1 = make_template(c1);
  const Scene s1 = build_scene(c1, t1);
  ASSERT_TRUE(t1.reframed());
  // Exported as a run exports them.
  write_template_csv(dir.file("template.csv"), t1);
  write_poses_csv(dir.file("final_poses.csv"), s1.state, &s1.box);
  const Case c2 = read_case_string(file_case(dir.file("template.csv"), dir.file("final_poses.csv")), "second.toml");
  const PlateletTemplate t2 = make_template(c2);
  const Scene s2 = build_scene(c2, t2);
  EXPECT_FALSE(t2.reframed()) << t2.file_com.x << " " << t2.file_axes.w;
  ASSERT_EQ(t2.count(), t1.count());
  for (int i = 0; i < t1.count(); ++i) {
    EXPECT_EQ(t2.offset[i].x, t1.offset[i].x);
    EXPECT_EQ(t2.offset[i].y, t1.offset[i].y);
    EXPECT_EQ(t2.offset[i].z, t1.offset[i].z);
    EXPECT_EQ(t2.kind[i], t1.kind[i]);
  }
  ASSERT_EQ(s2.state.count(), s1.state.count());
  for (int k = 0; k < s1.state.count(); ++k) {
    EXPECT_EQ(s2.state.id[k], s1.state.id[k]);
    EXPECT_EQ(s2.state.pos[k].x, s1.state.pos[k].x);
    EXPECT_EQ(s2.state.pos[k].y, s1.state.pos[k].y);
    EXPECT_EQ(s2.state.pos[k].z, s1.state.pos[k].z);
    EXPECT_NEAR(s2.state.quat[k].w, s1.state.quat[k].w, 4e-16);
    EXPECT_NEAR(s2.state.quat[k].x, s1.state.quat[k].x, 4e-16);
  }
  const double err = max_distance(world_spheres(t2, s2.state), world_spheres(t1, s1.state));
  std::printf("export + re-import: largest sphere displacement %.3g um\n", err);
  EXPECT_LE(err, 1e-12);
  EXPECT_NEAR(t2.inertia.z, t1.inertia.z, 1e-12 * t1.inertia.z);
  EXPECT_THAT(s2.summary, HasSubstr("kept in its own frame"));
  // And a third time: the sphere rows do not drift (the header's inertia may differ in the last bits).
  write_template_csv(dir.file("template3.csv"), t2);
  auto rows = [](const std::string& text) { return text.substr(text.find("x,y,z,radius,kind")); };
  EXPECT_TRUE(rows(read_text(dir.file("template3.csv"))) == rows(read_text(dir.file("template.csv"))));
}

// The generated template has 16 jittered variants and the prism's inertia, which one CSV variant cannot carry:
// its template.h5 as a case's template_file, with the run's poses, is the same rigid bodies exactly.
TEST(Exchange, TemplateH5AndPosesReadBackAreTheIdentityForEveryVariant) {
  TempDir dir("exchange_h5");
  const PlateletTemplate& g = default_template();
  ASSERT_EQ(g.variants, 16);
  PlateletState s = random_poses(40, 11);
  const Box box = cube6();
  write_template_h5(dir.file("template.h5"), g);
  write_poses_csv(dir.file("final_poses.csv"), s, &box);
  const std::string text = "[run]\nname = \"h5\"\n[platelet]\ntemplate_file = \"" + dir.file("template.h5") + "\"\n" +
                           std::string(kSmallCaseLaw) + "[scene]\nsource = \"file\"\nposes_file = \"" +
                           dir.file("final_poses.csv") + "\"\n[time]\ndt = 1e-4\n";
  const Case c = read_case_string(text, "h5.toml");
  const PlateletTemplate t = make_template(c);
  const Scene sc = build_scene(c, t);
  EXPECT_FALSE(t.reframed());
  ASSERT_EQ(t.variants, g.variants);
  ASSERT_EQ(t.offset.size(), g.offset.size());
  for (size_t k = 0; k < g.offset.size(); ++k) {
    EXPECT_EQ(t.offset[k].x, g.offset[k].x);
    EXPECT_EQ(t.offset[k].y, g.offset[k].y);
    EXPECT_EQ(t.offset[k].z, g.offset[k].z);
  }
  EXPECT_EQ(t.kind, g.kind);
  EXPECT_EQ(t.mass, g.mass);
  EXPECT_EQ(t.inertia.x, g.inertia.x);
  EXPECT_EQ(t.inertia.z, g.inertia.z);
  EXPECT_EQ(t.thickness, g.thickness);
  for (int k = 0; k < s.count(); ++k) {
    EXPECT_EQ(sc.state.id[k], s.id[k]);
    EXPECT_EQ(sc.state.pos[k].x, s.pos[k].x);
    EXPECT_EQ(sc.state.pos[k].z, s.pos[k].z);
  }
  const double err = max_distance(world_spheres(t, sc.state), world_spheres(g, s));
  std::printf("template.h5 + poses re-import: largest sphere displacement %.3g um\n", err);
  EXPECT_LE(err, 1e-12);
  EXPECT_THAT(sc.summary, HasSubstr("16 variant(s), body frame, mass and inertia as written"));
}

TEST(Exchange, KindIsReadAsFaceEdgeOrZeroOne) {
  TempDir dir("exchange_kind");
  write_text(dir.file("words.csv"), "x,y,z,radius,kind\n0,0,0,0.02,face\n0.5,0,0,0.01,edge\n");
  write_text(dir.file("numbers.csv"), "x,y,z,radius,kind\n0,0,0,0.02,0\n0.5,0,0,0.01,1\n");
  const PlateletTemplate a = read_template_csv(dir.file("words.csv")), b = read_template_csv(dir.file("numbers.csv"));
  ASSERT_EQ(a.count(), 2);
  ASSERT_EQ(b.count(), 2);
  EXPECT_EQ(a.kind[0], kFace);
  EXPECT_EQ(a.kind[1], kEdge);
  EXPECT_EQ(b.kind, a.kind);
  write_text(dir.file("two.csv"), "x,y,z,radius,kind\n0,0,0,0.02,2\n");
  EXPECT_THAT(error_of([&] { read_template_csv(dir.file("two.csv")); }),
              AllOf(HasSubstr("two.csv:2"), HasSubstr("0 = face, 1 = edge"), HasSubstr("'2'")));
}

// A poses file's box against the case: equal is accepted and recorded, different is an error naming both, a
// container with a periodic file is an error, no [scene.periodic] takes the file's box and says so.
TEST(Exchange, PosesFileBoxAgainstTheCaseIsCheckedAndRecorded) {
  TempDir dir("exchange_box");
  const PlateletTemplate g = one_variant_template();
  write_text(dir.file("t.csv"), template_csv_in_frame(g, {0, 0, 0}, {1, 0, 0, 0}, false));
  const Box box = cube6();
  write_poses_csv(dir.file("p.csv"), random_poses(4, 5), &box);
  auto scene_of = [&](const std::string& extra) {
    const Case c = read_case_string(file_case(dir.file("t.csv"), dir.file("p.csv"), extra), "box.toml");
    return build_scene(c, make_template(c));
  };
  const Scene from_file = scene_of("");
  EXPECT_TRUE(from_file.box.periodic[2]);
  EXPECT_EQ(from_file.box.hi.y, 6.0);
  EXPECT_THAT(from_file.summary, HasSubstr("from the box line of scene.poses_file " + dir.file("p.csv")));
  const Scene equal = scene_of("[scene.periodic]\nlo = [0.0, 0.0, 0.0]\nhi = [6.0, 6.0, 6.0]\n");
  EXPECT_THAT(equal.summary, HasSubstr("scene.periodic, equal to the box line"));
  const std::string err = error_of([&] { scene_of("[scene.periodic]\nlo = [0.0, 0.0, 0.0]\nhi = [5.0, 6.0, 6.0]\n"); });
  EXPECT_THAT(err, AllOf(HasSubstr("box.toml"), HasSubstr("scene.periodic"), HasSubstr("hi (5, 6, 6)"),
                         HasSubstr("hi (6, 6, 6)"), HasSubstr("p.csv")));
  const std::string axes =
      error_of([&] { scene_of("[scene.periodic]\nlo = [0.0, 0.0, 0.0]\nhi = [6.0, 6.0, 6.0]\naxes = [true, true, false]\n"); });
  EXPECT_THAT(axes, AllOf(HasSubstr("periodic xy)"), HasSubstr("periodic xyz")));
  const std::string cyl = error_of([&] { scene_of("[scene.container]\ntype = \"cylinder\"\n"); });
  EXPECT_THAT(cyl, AllOf(HasSubstr("scene.container.type"), HasSubstr("cylinder"), HasSubstr("p.csv")));
}

// `claydem analyze --poses --template`: the analysis of the configuration as the files give it, equal to the
// analysis of the same spheres in memory, with no step taken (the poses written back are the poses read).
TEST(Exchange, AnalyzeCommandTakesPosesAndATemplate) {
  TempDir dir("exchange_analyze");
  const PlateletTemplate g = one_variant_template();
  const Quat qf = quat_from_axis_angle({M_SQRT1_2, -M_SQRT1_2, 0}, M_PI);
  const Vec3 cf{0.05, -0.02, 0.01};
  write_text(dir.file("t.csv"), template_csv_in_frame(g, cf, qf, true));
  // A stack of three 0.0015 um apart and a fourth 0.0030 um above, in the body frame of g; then written for
  // the file's frame: x_file = x - R(q) c_f... i.e. the inverse of pose_from_file_frame.
  PlateletTemplate tf = read_template_csv(dir.file("t.csv"));
  finalize_external_template(tf, 1.0);
  PlateletState body;
  const double th = tf.thickness;
  const double z[4] = {0, th + 0.0015, 2 * (th + 0.0015), 3 * (th + 0.0015) + 0.0015};
  for (int k = 0; k < 4; ++k) body.add({2, 2, 2 + z[k]}, quat_from_axis_angle({0, 0, 1}, 0.3 * k));
  PlateletState file = body;
  for (int k = 0; k < 4; ++k) pose_to_file_frame(tf, file.pos[k], file.quat[k]);
  write_poses_csv(dir.file("p.csv"), file, nullptr);
  const std::string out = dir.file("an");
  const std::string cmd = std::string("'") + CLAYDEM_BINARY + "' analyze --poses '" + dir.file("p.csv") + "' --template '" +
                          dir.file("t.csv") + "' --out '" + out + "' > '" + dir.file("log") + "' 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0) << read_text(dir.file("log"));
  const std::string log = read_text(dir.file("log"));
  EXPECT_THAT(log, AllOf(HasSubstr("re-framed"), HasSubstr("no dynamics"), HasSubstr("FF 3"), HasSubstr("cohesive 2"),
                         HasSubstr("stacks 1")));
  const std::string json = read_text(out + "/p.json");
  EXPECT_THAT(json, AllOf(HasSubstr("\"FF\": 3"), HasSubstr("\"cohesive_FF\": 2"), HasSubstr("\"ff_separation\": \"paper\"")));
  // Bodies: one stack of 3 and one free platelet: two sizes, a fit through both points.
  EXPECT_THAT(json, HasSubstr("\"L_hi\": 3"));
  // The same analysis in memory, on the body-frame poses.
  const AnalysisResult r = analyze(tf, AnalysisOptions{}, body, {}, Box{});
  EXPECT_EQ(r.count[kContactFF], 3);
  EXPECT_EQ(r.cohesive_ff, 2);
  // Platelet centres written by the analysis are the body-frame (centre of mass) positions.
  const std::string plat = read_text(out + "/p.platelets.csv");
  char want[64];
  std::snprintf(want, sizeof want, "%.7g", body.pos[3].z);
  EXPECT_THAT(plat, HasSubstr(want));
  // The mean definition, asked for on the command line, is named in the output.
  const std::string cmd2 = std::string("'") + CLAYDEM_BINARY + "' analyze --poses '" + dir.file("p.csv") + "' --template '" +
                           dir.file("t.csv") + "' --ff-separation mean --out '" + out + "2' > '" + dir.file("log2") + "' 2>&1";
  ASSERT_EQ(std::system(cmd2.c_str()), 0) << read_text(dir.file("log2"));
  EXPECT_THAT(read_text(out + "2/p.json"), HasSubstr("\"ff_separation\": \"mean\""));
  // A box that disagrees with the file's: refused, naming both.
  const Box box = cube6();
  write_poses_csv(dir.file("pb.csv"), file, &box);
  const std::string cmd3 = std::string("'") + CLAYDEM_BINARY + "' analyze --poses '" + dir.file("pb.csv") + "' --template '" +
                           dir.file("t.csv") + "' --box 0 5 0 6 0 6 --out '" + out + "3' > '" + dir.file("log3") + "' 2>&1";
  EXPECT_NE(std::system(cmd3.c_str()), 0);
  EXPECT_THAT(read_text(dir.file("log3")), AllOf(HasSubstr("--box 0 5 0 6 0 6"), HasSubstr("0 6 0 6 0 6")));
  // --case: the case's template (the same CSV), its [analysis] section and its geometry.
  write_text(dir.file("c.toml"), file_case(dir.file("t.csv"), dir.file("p.csv"), "") +
                                     "[analysis]\nff_separation = \"mean\"\nfit_min_size = 2\n");
  const std::string cmd4 = std::string("'") + CLAYDEM_BINARY + "' analyze --poses '" + dir.file("p.csv") + "' --case '" +
                           dir.file("c.toml") + "' --out '" + out + "4' > '" + dir.file("log4") + "' 2>&1";
  ASSERT_EQ(std::system(cmd4.c_str()), 0) << read_text(dir.file("log4"));
  EXPECT_THAT(read_text(out + "4/p.json"), AllOf(HasSubstr("\"ff_separation\": \"mean\""), HasSubstr("\"FF\": 3"),
                                                HasSubstr("\"cohesive_FF\": 2"), HasSubstr("\"range_L_min\": 2")));
  // Only size 3 is in the range 2..: one point, no fit, and the line says so.
  EXPECT_THAT(read_text(dir.file("log4")), HasSubstr("D: no fit"));
  // A case whose [scene.periodic] disagrees with the poses file's box line: refused, naming both.
  write_text(dir.file("c5.toml"), file_case(dir.file("t.csv"), dir.file("pb.csv"),
                                            "[scene.periodic]\nlo = [0.0, 0.0, 0.0]\nhi = [6.0, 6.0, 7.0]\n"));
  const std::string cmd5 = std::string("'") + CLAYDEM_BINARY + "' analyze --poses '" + dir.file("pb.csv") + "' --case '" +
                           dir.file("c5.toml") + "' --out '" + out + "5' > '" + dir.file("log5") + "' 2>&1";
  EXPECT_NE(std::system(cmd5.c_str()), 0);
  EXPECT_THAT(read_text(dir.file("log5")), AllOf(HasSubstr("hi (6, 6, 7)"), HasSubstr("hi (6, 6, 6)")));
}

// A run directory kept without template.h5 (scripts/keep_run.sh drops it) holds only variant 0 in template.csv.
// Analysing it once gave every platelet variant 0's spheres: overlaps of -0.01 um and other contact counts in the
// kept reduced runs. The variants are now rebuilt from case.resolved.toml, checked against the CSV, or refused.
TEST(Exchange, KeptRunWithoutTemplateH5AnalysesEveryVariant) {
  TempDir dir("exchange_kept");
  PlateletState s = random_poses(8, 5);
  write_poses_csv(dir.file("final_poses.csv"), s, nullptr);
  const std::string text = "[run]\nname = \"kept\"\n" + std::string(kSmallCaseLaw) +
                           "[scene]\nsource = \"file\"\nposes_file = \"" + dir.file("final_poses.csv") +
                           "\"\n[time]\ndt = 1e-4\n";
  write_text(dir.file("case.resolved.toml"), text);
  const PlateletTemplate g = make_template(read_case_string(text, "kept.toml"));
  ASSERT_EQ(g.variants, 16);
  write_template_csv(dir.file("template.csv"), g);
  // The CSV alone reads as one variant: the bodies a kept run's analysis used to get.
  ASSERT_EQ(read_template_csv(dir.file("template.csv")).variants, 1);
  const PlateletTemplate t = run_template_from_csv(dir.path.string());
  ASSERT_EQ(t.variants, 16);
  ASSERT_EQ(t.offset.size(), g.offset.size());
  double worst = 0;
  for (size_t k = 0; k < g.offset.size(); ++k) worst = std::max(worst, norm(t.offset[k] - g.offset[k]));
  EXPECT_EQ(worst, 0.0);
  // Variant 5 differs from variant 0 by the jitter: reading the CSV alone would have moved its spheres.
  double jitter = 0;
  for (int i = 0; i < g.count(); ++i) jitter = std::max(jitter, norm(g.offsets_of_platelet(5)[i] - g.offset[i]));
  EXPECT_GT(jitter, 1e-4);
  // And `claydem analyze RUN_DIR` reads its template through the same path.
  EXPECT_EQ(load_run_inputs(dir.path.string()).tmpl.variants, 16);
  // A CSV that is not the case's variant 0 is refused, naming the file.
  PlateletTemplate moved = g;
  moved.offset[3].x += 1e-6;
  write_template_csv(dir.file("template.csv"), moved);
  EXPECT_THAT(error_of([&] { run_template_from_csv(dir.path.string()); }),
              AllOf(HasSubstr("template.csv"), HasSubstr("variant 0 of 16"), HasSubstr("restore template.h5")));
  // No case to rebuild from: refused too.
  write_template_csv(dir.file("template.csv"), g);
  std::remove(dir.file("case.resolved.toml").c_str());
  EXPECT_THAT(error_of([&] { run_template_from_csv(dir.path.string()); }), HasSubstr("no case.resolved.toml"));
}
