// Outputs and exchange formats: HDF5 snapshots and poses CSV round trip exactly (every double bit for bit, the
// periodic box included), hand-written poses files read as documented, malformed files are rejected with the
// line named.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <hdf5.h>

#include <functional>
#include <random>

#include "config_io.hpp"
#include "output.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;
using ::testing::AllOf;
using ::testing::HasSubstr;

namespace {

// Platelet states with arbitrary (full-mantissa) values and non-sequential ids.
PlateletState random_state(int n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-3.0, 3.0), v(0.0, 1.0);
  PlateletState s;
  for (int i = 0; i < n; ++i) {
    s.add({u(rng), u(rng), u(rng)}, random_quaternion(v(rng), v(rng), v(rng)));
    s.id.back() = 1000 - 7 * i;
    s.vel.back() = {u(rng), u(rng), u(rng)};
    s.angmom.back() = {u(rng) * 1e-3, u(rng) * 1e-3, u(rng) * 1e-3};
    s.force.back() = {u(rng) * 1e3, u(rng), u(rng) * 1e-9};
    s.torque.back() = {u(rng), u(rng) * 1e-5, u(rng)};
  }
  return s;
}

void expect_vec_eq(Vec3 a, Vec3 b, const std::string& what) {
  EXPECT_EQ(a.x, b.x) << what;
  EXPECT_EQ(a.y, b.y) << what;
  EXPECT_EQ(a.z, b.z) << what;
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

TEST(IO, SnapshotRoundTripIsExact) {
  TempDir dir("snapshot");
  Snapshot s;
  s.state = random_state(5, 1);
  Wall bottom;
  bottom.name = "bottom";
  bottom.point = {0.1, -0.2, 0.0};
  bottom.normal = {0, 0, 1};
  Wall top;
  top.name = "top";
  top.point = {0, 0, 19.87654321};
  top.normal = {0, 0, -1};
  top.speed = -1.25e-3;
  Wall cyl;
  cyl.name = "cylinder";
  cyl.type = WallType::CylinderInside;
  cyl.radius = 5.000000001;
  s.walls = {bottom, top, cyl};
  s.box.lo = {-1.5, 0.25, 3.0};
  s.box.hi = {2.5, 4.125, 9.0};
  s.box.periodic[0] = true;
  s.box.periodic[2] = true;
  s.step = 123456789012LL;
  s.time = 9876.54321;
  s.stage = "settle_1";
  s.case_name = "round trip";
  const std::string path = dir.file("snap.h5");
  write_snapshot_h5(path, s);
  const Snapshot r = read_snapshot_h5(path);
  ASSERT_EQ(r.state.count(), 5);
  for (int i = 0; i < 5; ++i) {
    const std::string w = "platelet " + std::to_string(i);
    EXPECT_EQ(r.state.id[i], s.state.id[i]) << w;
    expect_vec_eq(r.state.pos[i], s.state.pos[i], w + " pos");
    expect_vec_eq(r.state.vel[i], s.state.vel[i], w + " vel");
    expect_vec_eq(r.state.angmom[i], s.state.angmom[i], w + " angmom");
    expect_vec_eq(r.state.force[i], s.state.force[i], w + " force");
    expect_vec_eq(r.state.torque[i], s.state.torque[i], w + " torque");
    EXPECT_EQ(r.state.quat[i].w, s.state.quat[i].w) << w;
    EXPECT_EQ(r.state.quat[i].x, s.state.quat[i].x) << w;
    EXPECT_EQ(r.state.quat[i].y, s.state.quat[i].y) << w;
    EXPECT_EQ(r.state.quat[i].z, s.state.quat[i].z) << w;
  }
  ASSERT_EQ(r.walls.size(), 3u);
  for (size_t w = 0; w < 3; ++w) {
    EXPECT_EQ(r.walls[w].name, s.walls[w].name);
    EXPECT_EQ(r.walls[w].type, s.walls[w].type);
    expect_vec_eq(r.walls[w].point, s.walls[w].point, "wall point");
    expect_vec_eq(r.walls[w].normal, s.walls[w].normal, "wall normal");
    EXPECT_EQ(r.walls[w].radius, s.walls[w].radius);
    EXPECT_EQ(r.walls[w].speed, s.walls[w].speed);
  }
  expect_vec_eq(r.box.lo, s.box.lo, "box lo");
  expect_vec_eq(r.box.hi, s.box.hi, "box hi");
  EXPECT_TRUE(r.box.periodic[0]);
  EXPECT_FALSE(r.box.periodic[1]);
  EXPECT_TRUE(r.box.periodic[2]);
  EXPECT_EQ(r.step, s.step);
  EXPECT_EQ(r.time, s.time);
  EXPECT_EQ(r.stage, s.stage);
  EXPECT_EQ(r.case_name, s.case_name);
  // Written atomically: no temporary file is left beside it.
  int files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir.path)) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

TEST(IO, SnapshotWithoutWallsOrPlatelets) {
  TempDir dir("snapshot_empty");
  Snapshot s;
  s.stage = "none";
  s.case_name = "empty";
  write_snapshot_h5(dir.file("e.h5"), s);
  const Snapshot r = read_snapshot_h5(dir.file("e.h5"));
  EXPECT_EQ(r.state.count(), 0);
  EXPECT_TRUE(r.walls.empty());
  EXPECT_FALSE(r.box.any_periodic());
  EXPECT_EQ(r.case_name, "empty");
  // A missing file is an exception naming it (HDF5's own error stack silenced for this call).
  H5E_auto2_t func;
  void* data;
  H5Eget_auto2(H5E_DEFAULT, &func, &data);
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  EXPECT_THAT(error_of([&] { read_snapshot_h5(dir.file("absent.h5")); }), HasSubstr("absent.h5"));
  H5Eset_auto2(H5E_DEFAULT, func, data);
}

TEST(IO, PosesCsvRoundTripWithBox) {
  TempDir dir("poses");
  const PlateletState s = random_state(7, 2);
  Box box;
  box.lo = {-1.0000000000000002, 0.1, -0.3};
  box.hi = {3.14159265358979, 2.718281828459045, 1.0 / 3.0};
  for (auto& p : box.periodic) p = true;
  const std::string path = dir.file("poses.csv");
  write_poses_csv(path, s, &box);
  EXPECT_THAT(read_text(path), HasSubstr("# box xlo xhi ylo yhi zlo zhi: "));
  const PosesFile f = read_poses_csv(path);
  ASSERT_EQ(f.state.count(), 7);
  ASSERT_TRUE(f.box.has_value());
  expect_vec_eq(f.box->lo, box.lo, "box lo");
  expect_vec_eq(f.box->hi, box.hi, "box hi");
  for (int a = 0; a < 3; ++a) EXPECT_TRUE(f.box->periodic[a]);
  for (int i = 0; i < 7; ++i) {
    EXPECT_EQ(f.state.id[i], s.id[i]);
    expect_vec_eq(f.state.pos[i], s.pos[i], "pos");  // 17 significant digits: exact
    // Quaternions are renormalised on reading: equal to the last bit or two.
    EXPECT_NEAR(f.state.quat[i].w, s.quat[i].w, 4e-16);
    EXPECT_NEAR(f.state.quat[i].x, s.quat[i].x, 4e-16);
    EXPECT_NEAR(f.state.quat[i].y, s.quat[i].y, 4e-16);
    EXPECT_NEAR(f.state.quat[i].z, s.quat[i].z, 4e-16);
    // Velocities are not part of the format: read as zero.
    EXPECT_EQ(norm(f.state.vel[i]), 0.0);
  }
  // Without a periodic box there is no box line, and none is read back.
  write_poses_csv(dir.file("open.csv"), s, nullptr);
  EXPECT_EQ(read_text(dir.file("open.csv")).find("# box"), std::string::npos);
  EXPECT_FALSE(read_poses_csv(dir.file("open.csv")).box.has_value());
}

TEST(IO, HandWrittenPosesFile) {
  TempDir dir("poses_hand");
  write_text(dir.file("p.csv"),
             "# written by another code\n"
             "# box xlo xhi ylo yhi zlo zhi: 0 4 0 5 -1 1\n"
             "\n"
             "id,x,y,z,qw,qx,qy,qz\n"
             "3, 1.5, 2.5, 0.0, 1, 0, 0, 0\n"
             "8,0.5,0.25,-0.5,0.7071067811865476,0,0.7071067811865476,0\n");
  const PosesFile f = read_poses_csv(dir.file("p.csv"));
  ASSERT_EQ(f.state.count(), 2);
  EXPECT_EQ(f.state.id[0], 3);
  EXPECT_EQ(f.state.id[1], 8);
  EXPECT_EQ(f.state.pos[1].z, -0.5);
  EXPECT_NEAR(body_normal(f.state.quat[1]).x, 1.0, 1e-15);  // rotated 90 degrees about y
  ASSERT_TRUE(f.box.has_value());
  EXPECT_EQ(f.box->hi.y, 5.0);
  EXPECT_EQ(f.box->lo.z, -1.0);
  // Malformed files: the message names the file and line.
  write_text(dir.file("cols.csv"), "id,x,y,z,qw,qx,qy,qz\n1,0,0,0,1,0,0\n");
  EXPECT_THAT(error_of([&] { read_poses_csv(dir.file("cols.csv")); }),
              AllOf(HasSubstr("cols.csv:2"), HasSubstr("8 columns")));
  write_text(dir.file("quat.csv"), "1,0,0,0,1,1,0,0\n");
  EXPECT_THAT(error_of([&] { read_poses_csv(dir.file("quat.csv")); }),
              AllOf(HasSubstr("quat.csv:1"), HasSubstr("unit length")));
  write_text(dir.file("box.csv"), "# box xlo xhi ylo yhi zlo zhi: 0 4 0 5 1\n1,0,0,0,1,0,0,0\n");
  EXPECT_THAT(error_of([&] { read_poses_csv(dir.file("box.csv")); }), AllOf(HasSubstr("box.csv:1"), HasSubstr("6 numbers")));
  write_text(dir.file("nan.csv"), "1,zero,0,0,1,0,0,0\n");
  EXPECT_THAT(error_of([&] { read_poses_csv(dir.file("nan.csv")); }), AllOf(HasSubstr("nan.csv:1"), HasSubstr("zero")));
}

TEST(IO, TemplateCsvRejectsBadRows) {
  TempDir dir("template_bad");
  write_text(dir.file("t.csv"), "x,y,z,radius,kind\n0,0,0,0.02,face\n0.1,0,0,0.01,corner\n");
  EXPECT_THAT(error_of([&] { read_template_csv(dir.file("t.csv")); }),
              AllOf(HasSubstr("t.csv:3"), HasSubstr("corner")));
  write_text(dir.file("r.csv"), "0,0,0,-0.02,face\n");
  EXPECT_THAT(error_of([&] { read_template_csv(dir.file("r.csv")); }), AllOf(HasSubstr("r.csv:1"), HasSubstr("radius")));
}

TEST(IO, SeriesWriterCsvAndHdf5) {
  TempDir dir("series");
  {
    SeriesWriter w(dir.file("series.csv"), dir.file("series.h5"), {"step", "time_us", "kinetic_energy_fJ"});
    w.add_row({0, 0.0, 1.5});
    w.add_row({10, 0.25, 0.75});
    w.flush_h5();
    EXPECT_EQ(w.rows(), 2u);
    EXPECT_EQ(w.column("kinetic_energy_fJ")[1], 0.75);
  }
  const std::string csv = read_text(dir.file("series.csv"));
  EXPECT_THAT(csv, HasSubstr("step,time_us,kinetic_energy_fJ"));
  EXPECT_THAT(csv, HasSubstr("10,0.25,0.75"));
  EXPECT_TRUE(std::filesystem::exists(dir.file("series.h5")));
  EXPECT_GT(std::filesystem::file_size(dir.file("series.h5")), 0u);
}
