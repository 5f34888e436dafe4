// The ablation training configs load, and each differs from its robot's
// default teacher config only where the ablation says.
#include <gtest/gtest.h>
#include <google/protobuf/util/message_differencer.h>

#include "heft/common/paths.h"
#include "heft/rl/trainer.h"

namespace heft {
namespace {

using config::TrainConfig;

TrainConfig Load(const std::string& name) { return LoadTrainConfig(SourcePath("configs/train/" + name + ".textproto")); }

// `ablation` with the fields every ablation sets (its own run directory,
// its motions and env overrides) put back to the default's.
void ExpectOnlyDifferences(const std::string& robot, const std::string& ablation,
                           const std::function<void(TrainConfig*)>& undo) {
  const TrainConfig base = Load(robot + "_teacher");
  TrainConfig c = Load(robot + "_ablation_" + ablation);
  EXPECT_NE(c.run_dir(), base.run_dir());
  c.set_run_dir(base.run_dir());
  c.clear_env_overrides();
  undo(&c);
  std::string diff;
  google::protobuf::util::MessageDifferencer d;
  d.ReportDifferencesToString(&diff);
  EXPECT_TRUE(d.Compare(base, c)) << robot << "_ablation_" << ablation << ":\n" << diff;
}

TEST(AblationConfigs, PmgAblationsDifferOnlyInTheirMotionLibrary) {
  for (const std::string robot : {"g1", "l7"}) {
    for (const std::string name : {"mocap_no_noise", "mocap_generic_noise", "pmg"}) {
      const TrainConfig c = Load(robot + "_ablation_" + name);
      EXPECT_NE(c.motions().find("runs/" + robot + "/motions/"), std::string::npos) << c.motions();
      // No payload: the PMG comparison is no-payload tracking.
      EXPECT_FALSE(c.env_config().payload().enabled()) << robot << "_ablation_" << name;
      ExpectOnlyDifferences(robot, name, [](TrainConfig* t) {
        t->clear_motions();
        t->mutable_env_config()->mutable_payload()->clear_enabled();
      });
    }
  }
}

TEST(AblationConfigs, WpcAblationsDifferInPayloadCapsAndCurriculumOnly) {
  const TrainConfig wpc = Load("l7_ablation_wpc");
  EXPECT_NE(wpc.env_config().payload().caps_file().find("runs/l7/caps/pmg.caps"), std::string::npos);
  ExpectOnlyDifferences("l7", "wpc", [](TrainConfig* t) {
    t->clear_motions();
    t->mutable_env_config()->mutable_payload()->clear_caps_file();
  });
  // Each WPC-stage ablation trains something different from the others
  // and from PMG (which has no payload).
  const TrainConfig pmg = Load("l7_ablation_pmg");
  EXPECT_FALSE(pmg.env_config().payload().enabled());
  const TrainConfig no_expert = Load("l7_ablation_wpc_no_expert");
  EXPECT_TRUE(no_expert.env_config().payload().enabled());
  EXPECT_TRUE(wpc.env_config().payload().enabled());
  EXPECT_TRUE(no_expert.env_config().payload().caps_file().empty());
  EXPECT_EQ(no_expert.env_config().payload().global_cap_kg(), 30.0);
  ExpectOnlyDifferences("l7", "wpc_no_expert", [](TrainConfig* t) {
    t->clear_motions();
    t->mutable_env_config()->mutable_payload()->clear_global_cap_kg();
  });
  const TrainConfig fc = Load("l7_ablation_twist2_fc");
  EXPECT_EQ(fc.env_config().payload().curriculum(), config::PayloadConfig::EPISODE);
  ExpectOnlyDifferences("l7", "twist2_fc", [](TrainConfig* t) {
    t->clear_motions();
    t->mutable_env_config()->mutable_payload()->clear_curriculum();
  });
}

}  // namespace
}  // namespace heft
