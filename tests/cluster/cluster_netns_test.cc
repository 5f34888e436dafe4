// Multi-host: three network namespaces joined by veth pairs through a
// bridge (param_server + learner in one, a rollout worker in each of the
// others), discovering each other by configured unicast peers (multicast
// off). The test creates and removes the namespaces; nothing leaves them.
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "fmt/format.h"
#include "heft/cluster/process.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/rl/checkpoint.h"
#include "heft/transport/dds_config.h"
#include "tests/cluster/cluster_test_util.h"
#include "tests/testing/test_paths.h"

namespace heft::cluster {
namespace {

namespace fs = std::filesystem;
using testing::TempDir;

std::string IpBinary() {
  for (const char* p : {"/usr/sbin/ip", "/sbin/ip", "/usr/bin/ip", "/bin/ip"}) {
    if (fs::exists(p)) return p;
  }
  return "";
}

// Three namespaces: A holds bridge br0 (10.77.0.1); B and C hang off it by
// veth pairs (10.77.0.2, 10.77.0.3). Removed (with their links) on scope exit.
class Namespaces {
 public:
  explicit Namespaces(const std::string& ip) : ip_(ip) {
    const std::string tag = std::to_string(::getpid() % 100000);
    for (const char* n : {"a", "b", "c"}) names_.push_back("heft" + std::string(n) + tag);
    const auto& [a, b, c] = std::tie(names_[0], names_[1], names_[2]);
    ok_ = Run(fmt::format("{0} netns add {1} && {0} netns add {2} && {0} netns add {3}", ip, a, b, c));
    if (!ok_) return;
    ok_ = Run(fmt::format(
        "set -e; for n in {1} {2} {3}; do {0} -n $n link set lo up; done; "
        "{0} -n {1} link add br0 type bridge; {0} -n {1} addr add 10.77.0.1/24 dev br0; {0} -n {1} link set br0 up; "
        "{0} link add hva{4} netns {1} type veth peer name vb netns {2}; "
        "{0} link add hvc{4} netns {1} type veth peer name vc netns {3}; "
        "{0} -n {1} link set hva{4} master br0 up; {0} -n {1} link set hvc{4} master br0 up; "
        "{0} -n {2} addr add 10.77.0.2/24 dev vb; {0} -n {2} link set vb up; "
        "{0} -n {3} addr add 10.77.0.3/24 dev vc; {0} -n {3} link set vc up",
        ip, a, b, c, tag));
  }
  ~Namespaces() {
    for (const auto& n : names_) Run(fmt::format("{} netns del {} 2> /dev/null", ip_, n));
  }
  bool ok() const { return ok_; }
  const std::string& name(int i) const { return names_[i]; }

 private:
  static bool Run(const std::string& cmd) { return std::system(("bash -c '" + cmd + "' 2>&1").c_str()) == 0; }
  std::string ip_;
  std::vector<std::string> names_;
  bool ok_ = false;
};

TEST(ClusterMultiHost, ThreeNamespacesTrainTogetherOverUnicastPeers) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to create network namespaces";
  const std::string ip = IpBinary();
  if (ip.empty()) GTEST_SKIP() << "no ip(8) binary (iproute2)";
  Namespaces ns(ip);
  // Root with iproute2 can make namespaces: a failure here is a failure.
  ASSERT_TRUE(ns.ok()) << "could not create the namespaces, veth pairs and bridge";

  TempDir dir;
  const int iterations = 4;
  const auto proto = testing::TinyClusterProto(dir.File("run"), iterations, /*domain=*/76, /*num_workers=*/2);
  const std::string config = dir.File("cluster.textproto");
  WriteFileAtomically(config, TextProtoString(proto));
  // One Cyclone config per "host": its own interface and the others' addresses.
  auto dds_file = [&](const std::string& name, const std::string& iface, std::vector<std::string> peers) {
    transport::DdsNetworkOptions o;
    o.interface_name = iface;
    o.peers = std::move(peers);
    const std::string path = dir.File(name + ".xml");
    WriteFileAtomically(path, transport::DdsConfigXml(o));
    return "CYCLONEDDS_URI=file://" + path;
  };
  const std::string env_a = dds_file("a", "br0", {"10.77.0.1", "10.77.0.2", "10.77.0.3"});
  const std::string env_b = dds_file("b", "vb", {"10.77.0.1", "10.77.0.2"});
  const std::string env_c = dds_file("c", "vc", {"10.77.0.1", "10.77.0.3"});
  auto in_ns = [&](int n, std::vector<std::string> argv) {
    argv.insert(argv.begin(), {ip, "netns", "exec", ns.name(n)});
    return argv;
  };
  const std::string logs = dir.File("logs");
  auto server = ChildProcess::Spawn(in_ns(0, {ServiceBinary("param_server"), "--config", config, "--id", "param_server"}),
                                    logs + "/param_server.log", {env_a});
  auto learner = ChildProcess::Spawn(in_ns(0, {ServiceBinary("learner"), "--config", config, "--id", "learner"}),
                                     logs + "/learner.log", {env_a});
  auto worker_b = ChildProcess::Spawn(
      in_ns(1, {ServiceBinary("rollout_worker"), "--config", config, "--index", "0", "--id", "worker-b"}),
      logs + "/worker-b.log", {env_b});
  auto worker_c = ChildProcess::Spawn(
      in_ns(2, {ServiceBinary("rollout_worker"), "--config", config, "--index", "1", "--id", "worker-c"}),
      logs + "/worker-c.log", {env_c});
  // The learner exits when its budget is spent.
  ASSERT_TRUE(learner.Wait(300)) << "learner did not finish; see " << logs;
  EXPECT_EQ(learner.exit_code(), 0) << learner.Describe() << "; see " << logs;
  const auto result = testing::ReadResult(dir.File("run/learner_result.txt"));
  ASSERT_FALSE(result.empty()) << "no learner_result.txt; see " << logs;
  EXPECT_EQ(result.at("iterations"), std::to_string(iterations));
  EXPECT_EQ(result.at("chunks_rejected"), "0");
  // Both remote workers' chunks were trained on ("id:accepted,...").
  const std::string& accepted = result.at("workers_accepted");
  for (const char* id : {"worker-b:", "worker-c:"}) {
    const size_t at = accepted.find(id);
    ASSERT_NE(at, std::string::npos) << accepted;
    EXPECT_GT(std::stoll(accepted.substr(at + std::strlen(id))), 0) << accepted;
  }
  EXPECT_EQ(std::stoll(result.at("version")), iterations + 1);
  for (auto* p : {&worker_b, &worker_c, &server}) p->Stop(10);
  EXPECT_TRUE(fs::exists(dir.File("run/params")));
}

}  // namespace
}  // namespace heft::cluster
