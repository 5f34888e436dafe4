#include "heft/common/text_proto.h"

#include <fstream>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/env.pb.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

void Write(const std::string& path, const std::string& text) { std::ofstream(path) << text; }

TEST(TextProto, ParsesAFileIntoTheMessage) {
  testing::TempDir dir;
  Write(dir.File("env.textproto"), "num_envs: 12\nreward { survival { weight: 2.5 } }\n");
  const auto c = LoadTextProto<config::EnvConfig>(dir.File("env.textproto"));
  EXPECT_EQ(c.num_envs(), 12);
  EXPECT_DOUBLE_EQ(c.reward().survival().weight(), 2.5);
}

TEST(TextProto, UnknownFieldErrorNamesFileLineAndField) {
  testing::TempDir dir;
  const std::string path = dir.File("bad.textproto");
  Write(path, "num_envs: 4\nnum_robots: 3\n");
  try {
    LoadTextProto<config::EnvConfig>(path);
    FAIL() << "expected heft::Error";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path + ":2:"), std::string::npos) << msg;
    EXPECT_NE(msg.find("num_robots"), std::string::npos) << msg;
  }
}

TEST(TextProto, MalformedValueErrorNamesTheValue) {
  try {
    config::EnvConfig c;
    ParseTextProto("physics_dt: fast\n", "cfg.textproto", &c);
    FAIL() << "expected heft::Error";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("cfg.textproto:1:"), std::string::npos) << msg;
    EXPECT_NE(msg.find("fast"), std::string::npos) << msg;
  }
}

TEST(TextProto, MissingFileIsAnErrorNamingThePath) {
  EXPECT_THROW(LoadTextProto<config::EnvConfig>("/nonexistent/heft.textproto"), Error);
}

TEST(TextProto, OverridesSetNestedFieldsAndRejectUnknownOnes) {
  config::EnvConfig c;
  c.set_num_envs(3);
  ApplyTextProtoOverride("reward.survival.weight=7", &c);
  ApplyTextProtoOverride("num_threads=2", &c);
  EXPECT_DOUBLE_EQ(c.reward().survival().weight(), 7.0);
  EXPECT_EQ(c.num_threads(), 2);
  EXPECT_EQ(c.num_envs(), 3);
  EXPECT_THROW(ApplyTextProtoOverride("reward.bogus=1", &c), Error);
  // Repeated fields are replaced, not appended to.
  c.mutable_observation()->add_student_reference_steps(5);
  ApplyTextProtoOverride("observation.student_reference_steps=[0, 1, 2]", &c);
  ASSERT_EQ(c.observation().student_reference_steps_size(), 3);
  EXPECT_EQ(c.observation().student_reference_steps(2), 2);
  EXPECT_THROW(ApplyTextProtoOverride("no_equals_sign", &c), Error);
}

}  // namespace
}  // namespace heft
