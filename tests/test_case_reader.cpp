// The case reader: a valid minimal case parses to the values written; each kind of bad input is rejected with a
// message naming the file, the key and (where it applies) the allowed range and unit. Every bad case below differs
// from the valid one in one place only, so each rejection is caused by that one change.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <iostream>
#include <string>
#include <vector>

#include "case.hpp"
#include "case_reader.hpp"
#include "test_helpers.hpp"

using namespace claydem;
using namespace claydem::test;
using ::testing::AllOf;
using ::testing::HasSubstr;

namespace {

const char* kFile = "cases/bad_case.toml";

// Sections the mutations append to ([platelet], [physics], [time], [output], [neighbours]) are left out here so
// that a test can add them whole.
const std::string kLaw = R"(
[law]
cutoff = 0.010

[law.FF]
A = 0.45
ell = 0.0024

[law.EF]
A = 0.05
B = 0.001
ell = 0.0024

[law.EE]
A = 0.05
ell = 0.0024

[law.FW]
A = 0.45
ell = 0.0024

[law.EW]
A = 0.05
ell = 0.0024
)";

const std::string kScene = R"(
[scene]
source = "explicit"

[[scene.platelet]]
pos = [0.0, 0.0, 0.0]

[[scene.platelet]]
pos = [0.0, 0.0, 0.05]
quat = [1.0, 0.0, 0.0, 0.0]
vel = [0.0, 0.0, -0.1]
)";

const std::string kStage = R"(
[[stages]]
type = "settle"
name = "short"
max_time = 0.01
)";

std::string valid_case(const std::string& extra = "") {
  return "[run]\nname = \"reader\"\nseed = 3\n" + kLaw + kScene + kStage + extra;
}

// Replaces the first occurrence of `from` (which must exist) in the valid case.
std::string valid_with(const std::string& from, const std::string& to, const std::string& extra = "") {
  std::string s = valid_case(extra);
  const auto pos = s.find(from);
  EXPECT_NE(pos, std::string::npos) << "test bug: '" << from << "' not in the valid case";
  if (pos != std::string::npos) s.replace(pos, from.size(), to);
  return s;
}

// The message of the CaseError that reading `text` throws ("" if none). CLAYDEM_TEST_VERBOSE=1 prints them.
std::string error_of(const std::string& text, const std::vector<std::string>& overrides = {}) {
  try {
    read_case_string(text, kFile, overrides);
  } catch (const CaseError& e) {
    if (std::getenv("CLAYDEM_TEST_VERBOSE")) std::cout << "  message: " << e.what() << "\n";
    return e.what();
  } catch (const std::exception& e) {
    return std::string("not a CaseError: ") + e.what();
  }
  return "";
}

std::string file_error_of(const std::string& path) {
  try {
    read_case_file(path);
  } catch (const CaseError& e) {
    if (std::getenv("CLAYDEM_TEST_VERBOSE")) std::cout << "  message: " << e.what() << "\n";
    return e.what();
  } catch (const std::exception& e) {
    return std::string("not a CaseError: ") + e.what();
  }
  return "";
}

}  // namespace

TEST(CaseReader, ValidCaseParsesToTheValuesWritten) {
  const Case c = read_case_string(valid_case("\n[platelet]\ndensity = 2.7\n\n[physics]\ngravity = 2e-5\n"), kFile);
  EXPECT_EQ(c.file, kFile);
  EXPECT_EQ(c.name, "reader");
  EXPECT_EQ(c.seed, 3u);
  EXPECT_EQ(c.platelet.density, 2.7);
  EXPECT_EQ(c.gravity, 2e-5);
  EXPECT_EQ(c.law[static_cast<int>(LawClass::FF)].A, 0.45);
  EXPECT_EQ(c.law[static_cast<int>(LawClass::EF)].B, 0.001);
  EXPECT_EQ(c.law[static_cast<int>(LawClass::EE)].B, 0.0);  // default
  EXPECT_EQ(c.law_shape.alpha, 6);                          // defaults of the law shape
  EXPECT_EQ(c.law_shape.cutoff, 0.010);
  ASSERT_EQ(c.scene.explicit_pos.size(), 2u);
  EXPECT_EQ(c.scene.explicit_pos[1].z, 0.05);
  EXPECT_EQ(c.scene.explicit_vel[1].z, -0.1);
  ASSERT_EQ(c.stages.size(), 1u);
  EXPECT_EQ(c.stages[0].name, "short");
  EXPECT_EQ(c.stages[0].max_time, 0.01);
  EXPECT_FALSE(c.time.dt.has_value());  // automatic
  EXPECT_NE(c.resolved_toml.find("reader"), std::string::npos);
}

TEST(CaseReader, OverridesApplyBeforeValidation) {
  const Case c = read_case_string(valid_case(), kFile, {"law.cutoff=0.012", "run.name=swept", "time.dt=0.0001"});
  EXPECT_EQ(c.law_shape.cutoff, 0.012);
  EXPECT_EQ(c.name, "swept");
  ASSERT_TRUE(c.time.dt.has_value());
  EXPECT_EQ(*c.time.dt, 0.0001);
  // An override is validated like the file itself.
  EXPECT_THAT(error_of(valid_case(), {"platelet.density=2600"}),
              AllOf(HasSubstr(kFile), HasSubstr("platelet.density"), HasSubstr("g/cm^3")));
  EXPECT_THAT(error_of(valid_case(), {"platelet.densty=2.6"}), HasSubstr("unknown key(s): platelet.densty"));
  EXPECT_THAT(error_of(valid_case(), {"nonsense"}), HasSubstr("expected section.key=value"));
}

TEST(CaseReader, RejectsUnknownKeys) {
  EXPECT_THAT(error_of(valid_case("\n[platelet]\ndiamter = 1.0\n")),
              AllOf(HasSubstr(kFile), HasSubstr("unknown key(s): platelet.diamter")));
  EXPECT_THAT(error_of(valid_case("\n[phyiscs]\ngravity = 1e-5\n")),
              AllOf(HasSubstr(kFile), HasSubstr("phyiscs.gravity")));
  EXPECT_THAT(error_of(valid_with("ell = 0.0024\n\n[law.EF]", "ell = 0.0024\nC = 1.0\n\n[law.EF]")),
              AllOf(HasSubstr(kFile), HasSubstr("law.FF.C")));
  // Inside array-of-tables entries too, with the entry named.
  EXPECT_THAT(error_of(valid_with("pos = [0.0, 0.0, 0.0]", "pos = [0.0, 0.0, 0.0]\nspin = 1.0")),
              AllOf(HasSubstr(kFile), HasSubstr("[[scene.platelet]] #1"), HasSubstr("spin")));
  EXPECT_THAT(error_of(valid_with("max_time = 0.01", "max_time = 0.01\ndampng = 0.1")),
              AllOf(HasSubstr(kFile), HasSubstr("[[stages]] #1"), HasSubstr("dampng")));
}

TEST(CaseReader, RejectsMissingValues) {
  EXPECT_THAT(error_of(valid_with("A = 0.45\nell = 0.0024\n\n[law.EF]", "ell = 0.0024\n\n[law.EF]")),
              AllOf(HasSubstr(kFile), HasSubstr("law.FF.A"), HasSubstr("missing"), HasSubstr("nN")));
  EXPECT_THAT(error_of(valid_with("[law.EE]\nA = 0.05\nell = 0.0024", "[law.EE]\nA = 0.05")),
              AllOf(HasSubstr(kFile), HasSubstr("law.EE.ell"), HasSubstr("missing"), HasSubstr("um")));
  EXPECT_THAT(error_of(valid_with("pos = [0.0, 0.0, 0.05]", "")),
              AllOf(HasSubstr(kFile), HasSubstr("[[scene.platelet]] #2"), HasSubstr("pos"), HasSubstr("missing")));
  EXPECT_THAT(error_of(valid_with("source = \"explicit\"", "source = \"file\"")),
              AllOf(HasSubstr(kFile), HasSubstr("scene.poses_file"), HasSubstr("missing")));
}

TEST(CaseReader, RejectsWrongTypes) {
  EXPECT_THAT(error_of(valid_case("\n[platelet]\ndiameter = \"1.0\"\n")),
              AllOf(HasSubstr(kFile), HasSubstr("platelet.diameter"), HasSubstr("must be a number"),
                    HasSubstr("string")));
  EXPECT_THAT(error_of(valid_with("seed = 3", "seed = 3.5")),
              AllOf(HasSubstr(kFile), HasSubstr("run.seed"), HasSubstr("must be an integer")));
  EXPECT_THAT(error_of(valid_case("\n[output]\nhdf5 = 1\n")),
              AllOf(HasSubstr(kFile), HasSubstr("output.hdf5"), HasSubstr("true or false")));
  EXPECT_THAT(error_of(valid_with("name = \"reader\"", "name = 7")),
              AllOf(HasSubstr(kFile), HasSubstr("run.name"), HasSubstr("must be a string")));
  EXPECT_THAT(error_of(valid_with("pos = [0.0, 0.0, 0.0]", "pos = 0.0")),
              AllOf(HasSubstr(kFile), HasSubstr("pos"), HasSubstr("array")));
  EXPECT_THAT(error_of(valid_with("source = \"explicit\"", "source = \"explicit\"\nplatelets = [1]")),
              AllOf(HasSubstr(kFile), HasSubstr("scene.platelets"), HasSubstr("integer")));
  // A section given as a value.
  EXPECT_THAT(error_of("time = 3\n" + valid_case()), AllOf(HasSubstr(kFile), HasSubstr("time"), HasSubstr("table")));
}

TEST(CaseReader, RejectsOutOfRangeValues) {
  EXPECT_THAT(error_of(valid_with("cutoff = 0.010", "cutoff = -0.01")),
              AllOf(HasSubstr(kFile), HasSubstr("law.cutoff"), HasSubstr("-0.01"), HasSubstr("outside the allowed range"),
                    HasSubstr("(0, 0.2] um")));
  EXPECT_THAT(error_of(valid_with("A = 0.45", "A = -0.45")),  // a negative strength
              AllOf(HasSubstr(kFile), HasSubstr("law.FF.A"), HasSubstr("outside the allowed range"), HasSubstr("nN")));
  EXPECT_THAT(error_of(valid_case("\n[time]\nfactor = 3.0\n")),
              AllOf(HasSubstr(kFile), HasSubstr("time.factor"), HasSubstr("(0, 2]")));
  EXPECT_THAT(error_of(valid_case("\n[neighbours]\nskin = 0.0\n")),
              AllOf(HasSubstr(kFile), HasSubstr("neighbours.skin"), HasSubstr("um")));
  EXPECT_THAT(error_of(valid_with("quat = [1.0, 0.0, 0.0, 0.0]", "quat = [2.0, 0.0, 0.0, 0.0]")),
              AllOf(HasSubstr(kFile), HasSubstr("quat[0]"), HasSubstr("outside")));
  EXPECT_THAT(error_of(valid_with("[law]\n", "[law]\nbeta = 7\n")),
              AllOf(HasSubstr(kFile), HasSubstr("law.beta"), HasSubstr("law.alpha")));
  EXPECT_THAT(error_of(valid_case("\n[platelet]\njitter = 0.016\n")),  // = face_spacing / 2: spheres could coincide
              AllOf(HasSubstr(kFile), HasSubstr("platelet.jitter"), HasSubstr("face_spacing/2")));
  EXPECT_THAT(error_of(valid_with("source = \"explicit\"", "source = \"pile\"")),
              AllOf(HasSubstr(kFile), HasSubstr("scene.source"), HasSubstr("\"random\"")));
}

TEST(CaseReader, RejectsUnitSuspiciousValues) {
  // kg/m^3 instead of g/cm^3, and m/s^2 instead of um/us^2: the message says which unit is meant.
  EXPECT_THAT(error_of(valid_case("\n[platelet]\ndensity = 2600\n")),
              AllOf(HasSubstr(kFile), HasSubstr("platelet.density"), HasSubstr("2600"), HasSubstr("g/cm^3"),
                    HasSubstr("written 2.6")));
  EXPECT_THAT(error_of(valid_case("\n[physics]\ngravity = 10\n")),
              AllOf(HasSubstr(kFile), HasSubstr("physics.gravity"), HasSubstr("10"), HasSubstr("um/us^2"),
                    HasSubstr("1e-5")));
  EXPECT_THAT(error_of(valid_case("\n[physics]\ngravity = 9.81\n")), HasSubstr("physics.gravity"));
}

TEST(CaseReader, RejectsBadStageDefinitions) {
  EXPECT_THAT(error_of(valid_with("type = \"settle\"\n", "")),
              AllOf(HasSubstr(kFile), HasSubstr("[[stages]] #1"), HasSubstr("type"), HasSubstr("missing")));
  EXPECT_THAT(error_of(valid_with("type = \"settle\"", "type = \"explode\"")),
              AllOf(HasSubstr(kFile), HasSubstr("[[stages]] #1"), HasSubstr("explode"), HasSubstr("\"settle\"")));
  EXPECT_THAT(error_of(valid_with("max_time = 0.01", "")),
              AllOf(HasSubstr(kFile), HasSubstr("[[stages]] #1"), HasSubstr("max_time"), HasSubstr("missing"),
                    HasSubstr("us")));
  EXPECT_THAT(error_of(valid_with("max_time = 0.01", "max_time = -5.0")),
              AllOf(HasSubstr(kFile), HasSubstr("max_time"), HasSubstr("outside the allowed range")));
  EXPECT_THAT(error_of(valid_with("max_time = 0.01", "max_time = 0.01\nscale_factor = 1.5")),
              AllOf(HasSubstr(kFile), HasSubstr("scale_factor"), HasSubstr("outside")));
  EXPECT_THAT(error_of(valid_case(kStage)),  // the same stage twice: names must be unique
              AllOf(HasSubstr(kFile), HasSubstr("[[stages]] #2"), HasSubstr("short")));
  // `stages` not an array of tables.
  EXPECT_THAT(error_of("stages = 5\n" + valid_with(kStage, "")),
              AllOf(HasSubstr(kFile), HasSubstr("stages"), HasSubstr("array of tables")));
  EXPECT_THAT(error_of("stages = [1, 2]\n" + valid_with(kStage, "")),
              AllOf(HasSubstr(kFile), HasSubstr("[[stages]] #1"), HasSubstr("table")));
}

TEST(CaseReader, RejectsInconsistentScenes) {
  EXPECT_THAT(error_of(valid_with(kScene, "\n[scene]\nsource = \"random\"\nplatelets = 5\n")),
              AllOf(HasSubstr(kFile), HasSubstr("scene.container.type"), HasSubstr("container or a periodic box")));
  EXPECT_THAT(error_of(valid_case("\n[scene.container]\ntype = \"cylinder\"\n\n[scene.periodic]\nlo = [0.0, 0.0, 0.0]\n"
                                  "hi = [5.0, 5.0, 5.0]\n")),
              AllOf(HasSubstr(kFile), HasSubstr("periodic scene takes no container")));
  EXPECT_THAT(error_of(valid_case("\n[scene.periodic]\nlo = [0.0, 0.0, 0.0]\nhi = [5.0, -5.0, 5.0]\n")),
              AllOf(HasSubstr(kFile), HasSubstr("scene.periodic.hi")));
}

TEST(CaseReader, SyntaxErrorNamesFileAndLine) {
  const std::string msg = error_of("[run]\nname = \"x\"\nseed = = 3\n");
  EXPECT_THAT(msg, HasSubstr(std::string(kFile) + ":3:"));
}

TEST(CaseReader, IncludesMergeAndBadIncludesAreRejected) {
  TempDir dir("includes");
  // A good include: the law in a fragment (in a subfolder, path relative to the including file), the case's own
  // keys win over the fragment's.
  std::filesystem::create_directories(dir.path / "frag");
  write_text(dir.file("frag/law.toml"), kLaw + "\n[run]\nname = \"from_fragment\"\nseed = 11\n");
  write_text(dir.file("good.toml"),
             "include = [\"frag/law.toml\"]\n[run]\nname = \"own\"\n" + kScene + kStage);
  const Case c = read_case_file(dir.file("good.toml"));
  EXPECT_EQ(c.name, "own");
  EXPECT_EQ(c.seed, 11u);
  EXPECT_EQ(c.law[static_cast<int>(LawClass::FF)].A, 0.45);

  // A missing fragment: the message names the fragment's path.
  write_text(dir.file("missing.toml"), "include = [\"nowhere.toml\"]\n" + valid_case());
  EXPECT_THAT(file_error_of(dir.file("missing.toml")), AllOf(HasSubstr("nowhere.toml"), HasSubstr("cannot open")));
  // include must be an array of strings.
  write_text(dir.file("notarray.toml"), "include = \"frag/law.toml\"\n" + valid_case());
  EXPECT_THAT(file_error_of(dir.file("notarray.toml")),
              AllOf(HasSubstr("notarray.toml"), HasSubstr("include"), HasSubstr("array")));
  write_text(dir.file("notstring.toml"), "include = [3]\n" + valid_case());
  EXPECT_THAT(file_error_of(dir.file("notstring.toml")),
              AllOf(HasSubstr("notstring.toml"), HasSubstr("include"), HasSubstr("strings")));
  // A cycle.
  write_text(dir.file("a.toml"), "include = [\"b.toml\"]\n");
  write_text(dir.file("b.toml"), "include = [\"a.toml\"]\n");
  EXPECT_THAT(file_error_of(dir.file("a.toml")), AllOf(HasSubstr("include"), HasSubstr("cycle")));
  // A syntax error inside a fragment names the fragment and the line.
  write_text(dir.file("frag/broken.toml"), "[law]\ncutoff = = 1\n");
  write_text(dir.file("usesbroken.toml"), "include = [\"frag/broken.toml\"]\n" + valid_case());
  EXPECT_THAT(file_error_of(dir.file("usesbroken.toml")), HasSubstr("broken.toml:2:"));
  // A bad value that came from a fragment names the key (and the case that included it).
  write_text(dir.file("frag/dense.toml"), "[platelet]\ndensity = 2600\n");
  write_text(dir.file("usesdense.toml"), "include = [\"frag/dense.toml\"]\n" + valid_case());
  EXPECT_THAT(file_error_of(dir.file("usesdense.toml")),
              AllOf(HasSubstr("usesdense.toml"), HasSubstr("platelet.density"), HasSubstr("g/cm^3")));
  // A missing case file.
  EXPECT_THAT(file_error_of(dir.file("absent.toml")), AllOf(HasSubstr("absent.toml"), HasSubstr("cannot open")));
}

TEST(CaseReader, DemoCaseTextEqualsShippedFile) {
  const std::string shipped = read_text(std::string(CLAYDEM_SOURCE_DIR) + "/cases/demo/demo.toml");
  ASSERT_FALSE(shipped.empty());
  EXPECT_EQ(std::string(demo_case_text()), shipped);
  // And it is a valid case that builds the default template.
  const Case c = read_case_string(demo_case_text(), "<embedded demo case>");
  EXPECT_EQ(c.name, "demo");
  EXPECT_FALSE(c.stages.empty());
  const PlateletTemplate t = make_template(c);
  EXPECT_EQ(t.count(), 781);
}
