// DDS-only behaviour: how a DdsBus gets its network configuration, and how
// it reports bad input.
#include "heft/transport/dds_bus.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <optional>
#include <string>

#include "heft/common/paths.h"
#include "heft/transport/dds_config.h"
#include "tests/testing/test_paths.h"
#include "tests/transport/dds_test_util.h"

namespace heft::transport {
namespace {

using heft::testing::ErrorOf;
using testing::PinCycloneToLoopback;
using testing::UniqueTopic;
using testing::WaitFor;

// Restores CYCLONEDDS_URI (set or unset) when the test ends.
class ScopedCycloneUri {
 public:
  ScopedCycloneUri() {
    if (const char* v = std::getenv("CYCLONEDDS_URI")) saved_ = v;
  }
  ~ScopedCycloneUri() {
    if (saved_) {
      ::setenv("CYCLONEDDS_URI", saved_->c_str(), 1);
    } else {
      ::unsetenv("CYCLONEDDS_URI");
    }
  }

 private:
  std::optional<std::string> saved_;
};

TEST(DdsBus, RefusesToStartWithoutCycloneUriRatherThanUseTheExternalInterface) {
  ScopedCycloneUri restore;
  ::unsetenv("CYCLONEDDS_URI");
  const std::string error = ErrorOf([] { MakeDdsBus(testing::kDomainConfig); });
  EXPECT_NE(error.find("CYCLONEDDS_URI is not set"), std::string::npos) << error;
  EXPECT_NE(error.find("EnsureDdsConfig"), std::string::npos) << error;
}

TEST(DdsBus, EnsureDdsConfigSetsTheFileOnlyWhenTheVariableIsUnset) {
  ScopedCycloneUri restore;
  const std::string loopback = SourcePath("configs/dds/loopback.xml");
  ::setenv("CYCLONEDDS_URI", "<CycloneDDS/>", 1);
  EXPECT_EQ(EnsureDdsConfig(loopback), "<CycloneDDS/>");  // the operator's choice wins

  ::unsetenv("CYCLONEDDS_URI");
  EXPECT_EQ(EnsureDdsConfig(loopback), "file://" + loopback);
  EXPECT_EQ(std::string(std::getenv("CYCLONEDDS_URI")), "file://" + loopback);
  auto bus = MakeDdsBus(testing::kDomainConfig);  // configured from the file
  EXPECT_EQ(bus->Describe(), "dds domain 40");

  ::unsetenv("CYCLONEDDS_URI");
  const std::string error = ErrorOf([] { EnsureDdsConfig("configs/dds/no_such.xml"); });
  EXPECT_NE(error.find("configs/dds/no_such.xml"), std::string::npos) << error;
}

TEST(DdsBus, ConfigOverloadTakesXmlOrAFileAndIgnoresTheEnvironment) {
  ScopedCycloneUri restore;
  ::unsetenv("CYCLONEDDS_URI");
  const std::string topic = UniqueTopic("config_overload");
  auto from_xml = MakeDdsBus(testing::kDomainConfig, DdsConfigXml(LoopbackDdsOptions()));
  // The domain exists now: a second Bus joins it whatever its argument says.
  auto from_file = MakeDdsBus(testing::kDomainConfig, SourcePath("configs/dds/loopback.xml"));
  auto writer = from_xml->CreateWriter(topic, TopicQos{});
  auto reader = from_file->CreateReader(topic, TopicQos{});
  ASSERT_TRUE(WaitFor([&] { return writer->matched_readers() == 1; }, 5.0));
  ASSERT_TRUE(writer->Write("k", "through the config overload"));
  Sample s;
  ASSERT_TRUE(reader->Take(&s, 2.0));
  EXPECT_EQ(s.payload, "through the config overload");

  const std::string error = ErrorOf([] { MakeDdsBus(testing::kDomainErrors, "configs/dds/missing.xml"); });
  EXPECT_NE(error.find("configs/dds/missing.xml"), std::string::npos) << error;
}

TEST(DdsBus, ReportsABadConfigAndBadQosAsErrorsNamingWhatIsWrong) {
  PinCycloneToLoopback();
  std::string error = ErrorOf([] {
    MakeDdsBus(testing::kDomainErrors,
               "<CycloneDDS><Domain id=\"any\"><NoSuchSetting>1</NoSuchSetting>"
               "</Domain></CycloneDDS>");
  });
  EXPECT_NE(error.find("DDS domain 48"), std::string::npos) << error;

  error = ErrorOf([] { MakeDdsBus(300); });
  EXPECT_NE(error.find("domain id 300"), std::string::npos) << error;

  auto bus = MakeDdsBus(testing::kDomainErrors);
  TopicQos bad;
  bad.max_queued_samples = 0;
  error = ErrorOf([&] { bus->CreateWriter("heft_bad_qos", bad); });
  EXPECT_NE(error.find("'heft_bad_qos'"), std::string::npos) << error;
  EXPECT_NE(error.find("max_queued_samples 0"), std::string::npos) << error;

  error = ErrorOf([&] { bus->CreateReader("not a valid topic name!", TopicQos{}); });
  EXPECT_NE(error.find("'not a valid topic name!'"), std::string::npos) << error;
  EXPECT_NE(error.find("dds_create_topic"), std::string::npos) << error;
}

}  // namespace
}  // namespace heft::transport
