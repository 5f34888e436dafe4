#include "heft/rl/checkpoint.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/shipped_manifest.h"
#include "tests/testing/test_paths.h"

namespace heft {
namespace {

using testing::ErrorOf;

LearnerDims SmallDims() {
  LearnerDims d;
  d.teacher_obs = 6;
  d.student_obs = 5;
  d.privileged_obs = 4;
  d.critic_obs = 9;
  d.actions = 3;
  return d;
}

config::NetworkConfig SmallNet() {
  config::NetworkConfig n;
  for (int h : {16, 16}) n.add_actor_hidden(h);
  n.add_critic_hidden(16);
  n.add_encoder_hidden(8);
  n.set_latent_dim(4);
  n.add_adapter_hidden(8);
  return n;
}

TEST(Checkpoint, RoundTripsManifestAndTensors) {
  testing::TempDir dir;
  RmaLearner learner(SmallNet(), config::PpoConfig(), SmallDims(), 2, 1, 1);
  Checkpoint c;
  c.manifest.set_robot("g1");
  c.manifest.set_iteration(12);
  c.manifest.set_student_layout("a[1]@0");
  c.tensors = learner.ExportTensors();
  const std::string path = CheckpointPath(dir.File("ckpt"), config::TrainConfig::TEACHER, 12);
  WriteCheckpoint(path, c);
  EXPECT_EQ(LatestCheckpoint(dir.File("ckpt"), config::TrainConfig::TEACHER), path);
  const Checkpoint back = ReadCheckpoint(path);
  EXPECT_EQ(back.manifest.iteration(), 12);
  EXPECT_EQ(back.manifest.student_layout(), "a[1]@0");
  ASSERT_EQ(back.tensors.size(), c.tensors.size());
  for (const auto& [name, t] : c.tensors) EXPECT_EQ(back.tensors.at(name).data, t.data) << name;
  // A second learner takes the weights and acts identically.
  RmaLearner other(SmallNet(), config::PpoConfig(), SmallDims(), 2, 99, 1);
  other.ImportTensors(back.tensors, path);
  std::vector<float> teacher(12, 0.3f), student(10, -0.2f), priv(8, 0.1f), critic(18, 0.0f), a1(6), a2(6);
  ObsBatch obs{teacher.data(), student.data(), priv.data(), critic.data()};
  learner.ActDeterministic(obs, false, a1.data());
  other.ActDeterministic(obs, false, a2.data());
  EXPECT_EQ(a1, a2);
}

// A shipped file (listed in the manifest.textproto beside it) loads only as
// the manifest records it; unlisted files and directories without a
// manifest load as before; an invalid manifest is named.
TEST(ShippedManifest, AShippedFileMustMatchItsSizeAndCrc) {
  testing::TempDir dir;
  Checkpoint c;
  c.manifest.set_robot("g1");
  c.tensors["w"] = HostTensor{{2, 2}, {1, 2, 3, 4}};
  const std::string path = dir.File("student.policy"), other = dir.File("other.ckpt");
  WriteCheckpoint(path, c);
  WriteCheckpoint(other, c);
  const std::string bytes = ReadFileBytes(path);
  auto write_manifest = [&](int64_t size, uint64_t crc) {
    std::ofstream out(dir.File(kShippedManifestName));
    out << "robot: \"g1\"\nfiles { path: \"student.policy\" size: " << size << " crc64: " << crc
        << " role: \"student\" }\n";
  };
  write_manifest(static_cast<int64_t>(bytes.size()), Crc64(bytes));
  EXPECT_EQ(ReadCheckpoint(path).manifest.robot(), "g1");
  EXPECT_EQ(ReadCheckpoint(other).manifest.robot(), "g1") << "a file the manifest does not list";

  write_manifest(static_cast<int64_t>(bytes.size()), Crc64(bytes) ^ 1u);
  const std::string crc = ErrorOf([&] { ReadCheckpoint(path); });
  EXPECT_NE(crc.find(path + ": " + std::to_string(bytes.size()) + " bytes"), std::string::npos) << crc;
  EXPECT_NE(crc.find("the file is not the one shipped"), std::string::npos) << crc;
  // Another intact checkpoint of the same size (other weights) is not the
  // shipped one either: the CRC-64 tells them apart (their CRC-32s do not).
  {
    Checkpoint retrained = c;
    retrained.tensors["w"] = HostTensor{{2, 2}, {1, 2, 3, 5}};
    WriteCheckpoint(path, retrained);
    const std::string other_bytes = ReadFileBytes(path);
    ASSERT_EQ(other_bytes.size(), bytes.size());
    EXPECT_EQ(Crc32(other_bytes), Crc32(bytes));
    write_manifest(static_cast<int64_t>(bytes.size()), Crc64(bytes));
    EXPECT_NE(ErrorOf([&] { ReadCheckpoint(path); }).find("the file is not the one shipped"), std::string::npos);
    WriteCheckpoint(path, c);
  }
  write_manifest(static_cast<int64_t>(bytes.size()) + 1, Crc64(bytes));
  EXPECT_NE(ErrorOf([&] { ReadCheckpoint(path); }).find("records " + std::to_string(bytes.size() + 1) + " bytes"),
            std::string::npos);

  {
    std::ofstream out(dir.File(kShippedManifestName));
    out << "files { path: \"student.policy\" size: 3 }\n";
  }
  const std::string bad = ErrorOf([&] { ReadCheckpoint(path); });
  EXPECT_NE(bad.find("files[0]: needs path, size and crc64"), std::string::npos) << bad;
  {
    std::ofstream out(dir.File(kShippedManifestName));
    out << "files { path: \"sub/student.policy\" size: 3 crc64: 1 }\n";
  }
  const std::string sub = ErrorOf([&] { ReadCheckpoint(path); });
  EXPECT_NE(sub.find("must name a file beside the manifest"), std::string::npos) << sub;
  // A link elsewhere to a shipped file is checked against its manifest.
  write_manifest(static_cast<int64_t>(bytes.size()), Crc64(bytes) ^ 1u);
  testing::TempDir elsewhere;
  std::filesystem::create_symlink(path, elsewhere.File("linked.policy"));
  EXPECT_NE(ErrorOf([&] { ReadCheckpoint(elsewhere.File("linked.policy")); }).find("not the one shipped"),
            std::string::npos);
}

TEST(Checkpoint, ACorruptedCheckpointFailsItsChecksum) {
  testing::TempDir dir;
  Checkpoint c;
  c.manifest.set_robot("g1");
  c.tensors["w"] = HostTensor{{2, 2}, {1, 2, 3, 4}};
  const std::string path = dir.File("x.ckpt");
  WriteCheckpoint(path, c);
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(30);
    f.put('\x7f');
  }
  const std::string msg = ErrorOf([&] { ReadCheckpoint(path); });
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  EXPECT_NE(msg.find("checksum mismatch"), std::string::npos) << msg;
  // Truncated and foreign files too.
  std::filesystem::resize_file(path, 40);
  EXPECT_NE(ErrorOf([&] { ReadCheckpoint(path); }).find("truncated"), std::string::npos);
  std::ofstream(dir.File("junk.ckpt")) << "not a checkpoint at all, really";
  EXPECT_NE(ErrorOf([&] { ReadCheckpoint(dir.File("junk.ckpt")); }).find("not a heft checkpoint"), std::string::npos);
}

TEST(Checkpoint, TheManifestAloneParsesLikeTheFullCheckpoint) {
  Checkpoint c;
  c.manifest.set_robot("l7");
  c.manifest.set_phase(config::TrainConfig::ADAPTER);
  c.manifest.set_iteration(12);
  c.manifest.set_frames(34567);
  c.manifest.set_critic_layout("c[3]@0");
  c.tensors["w"] = HostTensor{{3, 1000}, std::vector<float>(3000, 0.25f)};
  c.tensors["a"] = HostTensor{{2}, {1, 2}};
  const std::string bytes = SerializeCheckpoint(c);
  const config::CheckpointManifest m = ParseCheckpointManifest(bytes, "blob");
  EXPECT_EQ(m.SerializeAsString(), ParseCheckpoint(bytes, "blob").manifest.SerializeAsString());
  EXPECT_EQ(m.robot(), "l7");
  EXPECT_EQ(m.phase(), config::TrainConfig::ADAPTER);
  EXPECT_EQ(m.iteration(), 12);
  EXPECT_EQ(m.frames(), 34567);
  // It verifies the bytes first, like every reader.
  std::string bad = bytes;
  bad[bad.size() / 2] ^= 0x40;
  EXPECT_NE(ErrorOf([&] { ParseCheckpointManifest(bad, "blob"); }).find("blob: checksum mismatch"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { ParseCheckpointManifest("junk", "blob"); }).find("not a heft checkpoint"), std::string::npos);
}

TEST(Checkpoint, TensorsOfOtherNetworkSizesAreRejectedByName) {
  RmaLearner small(SmallNet(), config::PpoConfig(), SmallDims(), 2, 1, 1);
  LearnerDims wider = SmallDims();
  wider.teacher_obs = 7;  // a different observation layout
  RmaLearner other(SmallNet(), config::PpoConfig(), wider, 2, 1, 1);
  const std::string msg = ErrorOf([&] { other.ImportTensors(small.ExportTensors(), "old.ckpt"); });
  EXPECT_NE(msg.find("old.ckpt"), std::string::npos) << msg;
  EXPECT_NE(msg.find("teacher_actor.0.weight"), std::string::npos) << msg;
}

TEST(Checkpoint, PruneKeepsTheNewest) {
  testing::TempDir dir;
  Checkpoint c;
  for (int it : {1, 5, 9, 13}) WriteCheckpoint(CheckpointPath(dir.File("d"), config::TrainConfig::TEACHER, it), c);
  PruneCheckpoints(dir.File("d"), config::TrainConfig::TEACHER, 2);
  EXPECT_FALSE(std::filesystem::exists(CheckpointPath(dir.File("d"), config::TrainConfig::TEACHER, 5)));
  EXPECT_TRUE(std::filesystem::exists(CheckpointPath(dir.File("d"), config::TrainConfig::TEACHER, 9)));
  EXPECT_EQ(LatestCheckpoint(dir.File("d"), config::TrainConfig::TEACHER),
            CheckpointPath(dir.File("d"), config::TrainConfig::TEACHER, 13));
  EXPECT_EQ(LatestCheckpoint(dir.File("d"), config::TrainConfig::STUDENT), "");
}

}  // namespace
}  // namespace heft
