#include "heft/transport/dds_config.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>
#include <string>

#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "tests/testing/test_paths.h"

namespace heft::transport {
namespace {

using heft::testing::ErrorOf;

DdsNetworkOptions NetnsTemplateOptions() {
  DdsNetworkOptions o;
  o.interface_name = "@INTERFACE@";
  o.peers = {"@PEER@"};
  return o;
}

// configs/dds/<name> must be exactly what the helper generates; with
// HEFT_UPDATE_DDS_CONFIGS=1 the test rewrites the file instead.
void ExpectConfigFileIsGenerated(const std::string& name, const DdsNetworkOptions& options) {
  const std::string path = SourcePath("configs/dds/" + name);
  const std::string expected = DdsConfigXml(options);
  const char* update = std::getenv("HEFT_UPDATE_DDS_CONFIGS");
  if (update != nullptr && std::string(update) == "1") std::ofstream(path, std::ios::binary) << expected;
  EXPECT_EQ(ReadFileOrThrow(path), expected)
      << path << " differs from DdsConfigXml(): run transport_tests with HEFT_UPDATE_DDS_CONFIGS=1 to regenerate";
}

TEST(DdsConfigXml, LoopbackFileIsTheHelpersOutputForLo) {
  ExpectConfigFileIsGenerated("loopback.xml", LoopbackDdsOptions());
}

TEST(DdsConfigXml, ContainerFileIsTheHelpersOutputForServicePeers) {
  ExpectConfigFileIsGenerated("container.xml", ContainerDdsOptions());
}

TEST(DdsConfigXml, LabelerContainerFileIsTheHelpersOutputForTheCoordinator) {
  ExpectConfigFileIsGenerated("labeler_container.xml", LabelerContainerDdsOptions());
}

TEST(DdsConfigXml, NetnsTemplateIsTheHelpersOutputWithPlaceholders) {
  ExpectConfigFileIsGenerated("netns_template.xml", NetnsTemplateOptions());
}

TEST(DdsConfigXml, LoopbackPinsLoDisablesMulticastAndListsThePeer) {
  const std::string xml = DdsConfigXml(LoopbackDdsOptions());
  EXPECT_NE(xml.find("<NetworkInterface name=\"lo\"/>"), std::string::npos);
  EXPECT_NE(xml.find("<AllowMulticast>false</AllowMulticast>"), std::string::npos);
  EXPECT_NE(xml.find("<Peer address=\"127.0.0.1\"/>"), std::string::npos);
  EXPECT_NE(xml.find("<ParticipantIndex>auto</ParticipantIndex>"), std::string::npos);
  EXPECT_NE(xml.find("<MaxAutoParticipantIndex>30</MaxAutoParticipantIndex>"), std::string::npos);
  EXPECT_NE(xml.find("<MaxMessageSize>65500B</MaxMessageSize>"), std::string::npos);
}

TEST(DdsConfigXml, NetnsOptionsNameTheVethAndEveryPeer) {
  DdsNetworkOptions o;
  o.interface_name = "veth-ps";
  o.peers = {"10.77.0.1", "10.77.0.2", "10.77.0.3"};
  o.max_participant_index = 12;
  const std::string xml = DdsConfigXml(o);
  EXPECT_NE(xml.find("<NetworkInterface name=\"veth-ps\"/>"), std::string::npos);
  for (const auto& p : o.peers) EXPECT_NE(xml.find("<Peer address=\"" + p + "\"/>"), std::string::npos) << p;
  EXPECT_NE(xml.find("<MaxAutoParticipantIndex>12</MaxAutoParticipantIndex>"), std::string::npos);
}

TEST(DdsConfigXml, ContainerOptionsPinNoInterface) {
  const std::string xml = DdsConfigXml(ContainerDdsOptions());
  EXPECT_EQ(xml.find("NetworkInterface"), std::string::npos);
  EXPECT_NE(xml.find("<Peer address=\"param-server\"/>"), std::string::npos);
  EXPECT_NE(xml.find("<Peer address=\"learner\"/>"), std::string::npos);
}

TEST(DdsConfigXml, RejectsOptionsThatCannotWork) {
  DdsNetworkOptions o = LoopbackDdsOptions();
  o.peers.clear();
  EXPECT_NE(ErrorOf([&] { DdsConfigXml(o); }).find("peers is empty"), std::string::npos);
  o = LoopbackDdsOptions();
  o.peers.push_back("10.0.0.1\"/><Evil");
  EXPECT_NE(ErrorOf([&] { DdsConfigXml(o); }).find("peer '10.0.0.1\"/><Evil'"), std::string::npos);
  o = LoopbackDdsOptions();
  o.max_message_size_bytes = 100000;
  EXPECT_NE(ErrorOf([&] { DdsConfigXml(o); }).find("max_message_size_bytes 100000"), std::string::npos);
  o = LoopbackDdsOptions();
  o.max_participant_index = 0;
  EXPECT_NE(ErrorOf([&] { DdsConfigXml(o); }).find("max_participant_index 0"), std::string::npos);
}

}  // namespace
}  // namespace heft::transport
