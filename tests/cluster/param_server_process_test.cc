// The param_server over Cyclone DDS on loopback, against a requester that
// is a real, SIGSTOPped process: this test binary again with
// HEFT_STALLED_REQUESTER=<domain>, running ParamServerPeer only. It asks for
// the latest version three times, takes the first reply chunk (so the
// server is replying) and stops itself with the rest unread: it
// acknowledges nothing more, and each reply holds the server's blob writer
// for its max_blocking_s.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <string>
#include <thread>

#include "heft/cluster/param_client.h"
#include "heft/cluster/param_server.h"
#include "heft/common/checksum.h"
#include "heft/transport/dds_bus.h"
#include "heft/transport/topics.h"
#include "tests/cluster/param_test_util.h"
#include "tests/testing/spawn_self.h"
#include "tests/testing/test_paths.h"
#include "tests/transport/dds_test_util.h"


namespace heft::cluster {
namespace {

using transport::testing::PinCycloneToLoopback;
using transport::testing::WaitFor;

constexpr int kDomain = 87;
constexpr const char* kPeerVariable = "HEFT_STALLED_REQUESTER";

TEST(ParamServerPeer, AsksThreeTimesThenStopsItself) {
  const char* domain = std::getenv(kPeerVariable);
  if (domain == nullptr) GTEST_SKIP() << "runs only as the stalled requester of ParamServerOverDds";
  PinCycloneToLoopback();
  auto bus = transport::MakeDdsBus(std::atoi(domain));
  auto replies = bus->CreateReader(transport::kParamBlobTopic, transport::ParamTransferQos());
  auto requests = bus->CreateWriter(transport::kParamRequestTopic, transport::ParamTransferQos());
  ASSERT_TRUE(WaitFor([&] { return requests->matched_readers() > 0 && replies->matched_writers() > 0; }, 15.0));
  for (uint64_t nonce = 1; nonce <= 3; ++nonce) {
    ASSERT_TRUE(requests->Write("stalled-worker", testing::RequestBytes("stalled-worker", 0, nonce)));
  }
  // The server has started replying once a first chunk is here; then stop, with the rest unread.
  transport::Sample first;
  ASSERT_TRUE(replies->Take(&first, 15.0)) << "no reply from the param_server";
  ::raise(SIGSTOP);
  // Only a SIGCONT (never sent: the parent kills it) would get here.
  std::this_thread::sleep_for(std::chrono::seconds(30));
}

// Spawns the stalled requester and waits until it has stopped itself.
class StalledRequester {
 public:
  StalledRequester() : pid_(testing::SpawnThisTestBinary("ParamServerPeer.*", kPeerVariable, std::to_string(kDomain))) {}
  ~StalledRequester() {
    if (pid_ > 0) {
      ::kill(pid_, SIGKILL);
      int status = 0;
      ::waitpid(pid_, &status, 0);
    }
  }
  // True once the process has stopped (SIGSTOP), within timeout_s.
  bool WaitStopped(double timeout_s) {
    return pid_ > 0 && WaitFor([&] {
             int status = 0;
             return ::waitpid(pid_, &status, WNOHANG | WUNTRACED) == pid_ && WIFSTOPPED(status);
           }, timeout_s);
  }

 private:
  pid_t pid_ = -1;
};

TEST(ParamServerOverDds, ASigstoppedRequesterDoesNotHoldOffTheLearnersUpload) {
  PinCycloneToLoopback();
  testing::TempDir tmp;
  auto bus = transport::MakeDdsBus(kDomain);
  ParamServerConfig config;
  config.set_keep_versions(3);
  config.set_chunk_bytes(1024);  // each reply is 201 chunks: it fills the stopped reader's 64 and waits
  config.set_heartbeat_period_s(0.2);
  config.set_upload_timeout_s(60.0);
  ParamServer server(*bus, config, tmp.File("params"), "param_server-dds-test");
  std::atomic<bool> stop{false};
  std::thread serving([&] { server.Run(stop); });
  struct Join {
    std::atomic<bool>& stop;
    std::thread& t;
    ~Join() {
      stop = true;
      t.join();
    }
  } join{stop, serving};

  ParamClient learner(*bus, "learner");
  ASSERT_TRUE(learner.Upload(1, testing::MakeCheckpointBlob(1, 50 * 1024, 1), 64 * 1024)) << learner.last_error();
  ASSERT_TRUE(WaitFor([&] { return server.stats().uploads_accepted == 1; }, 15.0));

  StalledRequester stalled;
  ASSERT_TRUE(stalled.WaitStopped(30.0)) << "the requester did not send its requests and stop";

  // The learner's upload of version 2 in 200 chunks, from a writer that gives up after 0.5 s of back-pressure.
  transport::TopicQos impatient = transport::ParamTransferQos();
  impatient.max_blocking_s = 0.5;
  auto upload = bus->CreateWriter(transport::kParamUploadTopic, impatient);
  ASSERT_TRUE(WaitFor([&] { return upload->matched_readers() > 0; }, 15.0));
  const std::string blob = testing::MakeCheckpointBlob(2, 50 * 1024, 2);
  const int chunk_bytes = 1024;
  const int count = static_cast<int>((blob.size() + chunk_bytes - 1) / chunk_bytes);
  for (int i = 0; i < count; ++i) {
    ParamChunk c;
    c.set_nonce(99);
    c.set_version(2);
    c.set_index(i);
    c.set_count(count);
    c.set_total_bytes(blob.size());
    c.set_crc32(Crc32(blob));
    c.set_data(blob.substr(static_cast<size_t>(i) * chunk_bytes, chunk_bytes));
    ASSERT_TRUE(upload->Write("learner", c.SerializeAsString())) << "chunk " << i << " of " << count
                                                                 << ": back-pressure from the param_server";
  }
  // (The count goes up after the version is stored: wait for the count.)
  EXPECT_TRUE(WaitFor([&] { return server.stats().uploads_accepted == 2; }, 60.0)) << server.stats().last_rejection;
  EXPECT_EQ(server.latest_version(), 2);
  EXPECT_GE(server.stats().replies_abandoned, 1);
}

}  // namespace
}  // namespace heft::cluster
