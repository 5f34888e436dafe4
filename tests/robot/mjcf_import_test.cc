// heft robot import on a small MJCF written the MuJoCo 3.x way (a fixture
// made for this test: actuatorfrcrange on a default class and on a joint,
// actuatorfrclimited, a jointactuatorfrc sensor, limits without
// autolimits, implicitfast, an option attribute 2.2.2 lacks, OBJ and STL meshes
// in a mesh directory, no floor).
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/common/text_proto.h"
#include "heft/robot/mjcf_import.h"
#include "heft/robot/robot_model.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

namespace fs = std::filesystem;

constexpr const char* kMjcf3x = R"(<mujoco model="biped3x">
  <compiler angle="radian" meshdir="meshes"/>
  <option integrator="implicitfast" timestep="0.002" sdf_iterations="10"/>
  <default>
    <default class="leg">
      <joint actuatorfrcrange="-40 40" damping="0.5" armature="0.01"/>
    </default>
  </default>
  <asset>
    <mesh name="foot" file="foot.obj"/>
    <mesh name="foot_stl" file="foot.stl"/>
  </asset>
  <worldbody>
    <body name="pelvis" pos="0 0 0.8">
      <freejoint name="floating_base"/>
      <inertial pos="0 0 0" mass="5" diaginertia="0.1 0.1 0.1"/>
      <site name="imu_in_pelvis"/>
      <geom type="box" size="0.1 0.15 0.05"/>
      <body name="head_link" pos="0 0 0.2">
        <geom type="sphere" size="0.08" mass="1"/>
      </body>
      <body name="left_thigh" pos="0 0.1 -0.1">
        <joint name="left_hip" axis="0 1 0" range="-1 1" class="leg"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="1"/>
        <body name="left_foot" pos="0 0 -0.3">
          <joint name="left_knee" axis="0 1 0" range="0 2" actuatorfrcrange="-60 60" actuatorfrclimited="true"/>
          <geom type="mesh" mesh="foot" mass="0.5"/>
        </body>
      </body>
      <body name="right_thigh" pos="0 -0.1 -0.1" childclass="leg">
        <joint name="right_hip" axis="0 1 0" range="-1 1"/>
        <geom type="capsule" fromto="0 0 0 0 0 -0.3" size="0.03" mass="1"/>
        <body name="right_foot" pos="0 0 -0.3">
          <joint name="right_knee" axis="0 1 0" range="0 2" actuatorfrcrange="-60 60"/>
          <geom type="mesh" mesh="foot_stl" mass="0.5"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="left_hip" joint="left_hip"/>
    <motor name="left_knee" joint="left_knee" ctrlrange="-50 50"/>
    <motor name="right_hip" joint="right_hip"/>
    <motor name="right_knee" joint="right_knee"/>
  </actuator>
  <sensor>
    <jointactuatorfrc name="left_knee_frc" joint="left_knee"/>
    <jointactuatorfrc name="right_knee_frc" joint="right_knee"/>
  </sensor>
  <keyframe>
    <key name="home" qpos="0 0 0.8 1 0 0 0 0.1 0.5 -0.1 0.5"/>
  </keyframe>
</mujoco>
)";

constexpr const char* kFootObj = "v 0 0 0\nv 0.1 0 0\nv 0 0.05 0\nv 0 0 -0.04\nf 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n";

// The same tetrahedron as a binary STL (80-byte header, a triangle count,
// then per triangle a normal, three vertices and a 2-byte attribute).
void WriteFootStl(const std::string& path) {
  const float v[4][3] = {{0, 0, 0}, {0.1f, 0, 0}, {0, 0.05f, 0}, {0, 0, -0.04f}};
  const int faces[4][3] = {{0, 1, 2}, {0, 3, 1}, {0, 2, 3}, {1, 3, 2}};
  std::ofstream out(path, std::ios::binary);
  const std::string header(80, ' ');
  out.write(header.data(), 80);
  const uint32_t count = 4;
  out.write(reinterpret_cast<const char*>(&count), 4);
  for (const auto& f : faces) {
    const float normal[3] = {0, 0, 0};  // readers recompute it
    out.write(reinterpret_cast<const char*>(normal), sizeof normal);
    for (int k : f) out.write(reinterpret_cast<const char*>(v[k]), sizeof v[k]);
    const uint16_t attribute = 0;
    out.write(reinterpret_cast<const char*>(&attribute), 2);
  }
}

std::string WriteFixture(const testing::TempDir& dir, const std::string& mjcf) {
  fs::create_directories(dir.File("src/meshes"));
  std::ofstream(dir.File("src/meshes/foot.obj")) << kFootObj;
  WriteFootStl(dir.File("src/meshes/foot.stl"));
  const std::string path = dir.File("src/biped3x.xml");
  std::ofstream(path) << mjcf;
  return path;
}

bool Contains(const std::vector<std::string>& lines, const std::string& what) {
  for (const auto& l : lines) {
    if (l.find(what) != std::string::npos) return true;
  }
  return false;
}

TEST(MjcfImport, AMuJoCo3ModelBecomesOne222LoadsAndASpecToFillIn) {
  testing::TempDir dir;
  const std::string src = WriteFixture(dir, kMjcf3x);
  // MuJoCo 2.2.2 refuses the file as it is.
  EXPECT_THROW(CompileMjcfOrThrow(src), Error);
  const MjcfImportReport report = ImportMjcf(src, dir.File("out"));
  std::printf("%s", report.Describe().c_str());
  EXPECT_EQ(report.num_joints, 4);
  EXPECT_NEAR(report.total_mass_kg, 5 + 1 + 2 * (1 + 0.5), 1e-9);
  EXPECT_TRUE(Contains(report.translated, "actuatorfrcrange (3.x) on 4 joints"));
  EXPECT_TRUE(Contains(report.translated, "ctrlrange on 3 actuators"));
  EXPECT_TRUE(Contains(report.translated, "texturedir"));
  EXPECT_TRUE(Contains(report.translated, "autolimits"));
  EXPECT_TRUE(Contains(report.translated, "integrator 'implicitfast' -> 'Euler'"));
  EXPECT_TRUE(Contains(report.translated, "meshdir"));
  EXPECT_TRUE(Contains(report.translated, "'floor' added"));
  EXPECT_TRUE(Contains(report.dropped, "2 jointactuatorfrc sensors"));
  EXPECT_TRUE(Contains(report.dropped, "attribute sdf_iterations"));

  // The written MJCF compiles on 2.2.2, meshes included, with the limits.
  mjModel* m = CompileMjcfOrThrow(report.mjcf_out);
  EXPECT_EQ(m->nu, 4);
  EXPECT_EQ(m->opt.integrator, mjINT_EULER);
  EXPECT_EQ(m->nmesh, 2) << "the OBJ and the STL mesh";
  // The STL's tetrahedron is the OBJ's: 4 faces, the same inertia under
  // the same mass.
  const int stl = mj_name2id(m, mjOBJ_MESH, "foot_stl"), obj = mj_name2id(m, mjOBJ_MESH, "foot");
  ASSERT_GE(stl, 0);
  EXPECT_EQ(m->mesh_facenum[stl], 4);
  EXPECT_EQ(m->mesh_facenum[obj], 4);
  const int lf = mj_name2id(m, mjOBJ_BODY, "left_foot"), rf = mj_name2id(m, mjOBJ_BODY, "right_foot");
  for (int k = 0; k < 3; ++k) EXPECT_NEAR(m->body_inertia[3 * rf + k], m->body_inertia[3 * lf + k], 1e-9) << k;
  EXPECT_GE(mj_name2id(m, mjOBJ_GEOM, "floor"), 0);
  EXPECT_EQ(m->nsensor, 0);
  const int hip = mj_name2id(m, mjOBJ_ACTUATOR, "left_hip"), knee = mj_name2id(m, mjOBJ_ACTUATOR, "left_knee");
  EXPECT_DOUBLE_EQ(m->actuator_ctrlrange[2 * hip + 1], 40.0) << "from the class's actuatorfrcrange";
  EXPECT_DOUBLE_EQ(m->actuator_ctrlrange[2 * knee + 1], 50.0) << "its own ctrlrange kept";
  EXPECT_TRUE(m->jnt_limited[mj_name2id(m, mjOBJ_JOINT, "left_knee")]) << "autolimits";
  mj_deleteModel(m);

  // The spec: what the model says, and a todo list that blocks loading.
  auto spec = LoadTextProto<config::RobotSpec>(report.spec_out);
  EXPECT_EQ(spec.name(), "biped3x");
  EXPECT_EQ(spec.root_joint(), "floating_base");
  EXPECT_EQ(spec.root_body(), "pelvis");
  EXPECT_EQ(spec.imu_site(), "imu_in_pelvis");
  EXPECT_EQ(spec.head_body(), "head_link");
  ASSERT_EQ(spec.joints_size(), 4);
  EXPECT_EQ(spec.joints(0).name(), "left_hip");
  EXPECT_DOUBLE_EQ(spec.joints(0).torque_limit_nm(), 40.0);
  EXPECT_DOUBLE_EQ(spec.joints(1).torque_limit_nm(), 50.0);
  EXPECT_DOUBLE_EQ(spec.joints(2).torque_limit_nm(), 40.0) << "right hip: its body's childclass";
  EXPECT_DOUBLE_EQ(spec.joints(3).torque_limit_nm(), 60.0) << "right knee: its own actuatorfrcrange";
  EXPECT_DOUBLE_EQ(spec.joints(0).armature(), 0.01);
  EXPECT_DOUBLE_EQ(spec.joints(1).default_pos(), 0.5) << "from keyframe 'home'";
  ASSERT_GT(spec.todo_size(), 0);
  try {
    RobotModel::Load(report.spec_out);
    FAIL() << "a spec with todo entries loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("field todo: still to fill in: joints.kp"), std::string::npos) << e.what();
  }

  // Filled in as a user would, it loads.
  spec.clear_todo();
  for (auto& j : *spec.mutable_joints()) {
    j.set_kp(50);
    j.set_kd(2);
    j.set_action_scale(0.25);
  }
  for (const char* b : {"head_link", "left_foot", "right_foot", "left_thigh", "right_thigh"}) spec.add_keypoint_bodies(b);
  spec.add_payload_bodies("left_thigh");
  spec.add_payload_bodies("right_thigh");
  spec.add_foot_bodies("left_foot");
  spec.add_foot_bodies("right_foot");
  spec.add_termination_keypoints("head_link");
  spec.set_standing_root_height_m(0.8);
  std::ofstream(report.spec_out) << TextProtoString(spec);
  auto robot = RobotModel::Load(report.spec_out);
  EXPECT_EQ(robot->num_joints(), 4);
  EXPECT_NEAR(robot->total_mass(), report.total_mass_kg, 1e-9);
}

TEST(MjcfImport, RefusesWhatItCannotMapNamingTheFileAndElement) {
  testing::TempDir dir;
  std::string mjcf = kMjcf3x;
  // An actuator kind 2.2.2 lacks: dropping it would drop a motor.
  mjcf.replace(mjcf.find("<motor name=\"right_knee\" joint=\"right_knee\"/>"),
               std::string("<motor name=\"right_knee\" joint=\"right_knee\"/>").size(),
               "<dcmotor name=\"right_knee\" joint=\"right_knee\"/>");
  const std::string src = WriteFixture(dir, mjcf);
  try {
    ImportMjcf(src, dir.File("out"));
    FAIL() << "an unknown actuator was dropped";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("biped3x.xml"), std::string::npos) << what;
    EXPECT_NE(what.find("dcmotor"), std::string::npos) << what;
  }
  // An attribute 2.2.2 lacks on a joint: it shapes the robot, so it is not dropped.
  std::string gravcomp = kMjcf3x;
  gravcomp.replace(gravcomp.find("range=\"0 2\" actuatorfrcrange=\"-60 60\" actuatorfrclimited"),
                   std::string("range=\"0 2\"").size(), "range=\"0 2\" actuatorgravcomp=\"true\"");
  testing::TempDir dir4;
  try {
    ImportMjcf(WriteFixture(dir4, gravcomp), dir4.File("out"));
    FAIL() << "an unknown joint attribute was dropped";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("<joint actuatorgravcomp=...>"), std::string::npos) << e.what();
  }
  // Writing over the source.
  testing::TempDir dir5;
  const std::string src5 = WriteFixture(dir5, kMjcf3x);
  EXPECT_THROW(ImportMjcf(src5, dir5.File("src")), Error);
  // No free joint.
  std::string fixed = kMjcf3x;
  fixed.replace(fixed.find("<freejoint name=\"floating_base\"/>"), std::string("<freejoint name=\"floating_base\"/>").size(), "");
  fixed.replace(fixed.find("<key name=\"home\" qpos=\"0 0 0.8 1 0 0 0 0.1 0.5 -0.1 0.5\"/>"),
                std::string("<key name=\"home\" qpos=\"0 0 0.8 1 0 0 0 0.1 0.5 -0.1 0.5\"/>").size(), "");
  testing::TempDir dir2;
  try {
    ImportMjcf(WriteFixture(dir2, fixed), dir2.File("out"));
    FAIL() << "a fixed-base model was imported";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no free joint"), std::string::npos) << e.what();
  }
  // Not XML at all.
  testing::TempDir dir3;
  try {
    ImportMjcf(WriteFixture(dir3, "<mujoco><worldbody>"), dir3.File("out"));
    FAIL() << "a truncated file was imported";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not XML"), std::string::npos) << e.what();
  }
  try {
    ImportMjcf(dir3.File("missing.xml"), dir3.File("out"));
    FAIL() << "a missing file was imported";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("missing.xml: no such MJCF file"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace heft
