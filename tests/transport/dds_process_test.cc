// The DDS bus between two processes over loopback UDP: the path services
// use, with fragmentation, acknowledgements and retransmits (two Buses in
// one process never touch the network). The peer is this test binary run
// again with HEFT_DDS_PEER set, executing DdsPeerProcess only.
//
// Topics of one test share a prefix: <prefix>_ping (parent -> peer),
// <prefix>_pong (peer -> parent), <prefix>_ctl (parent -> peer commands,
// transient-local and keyed by peer id, so a late peer still sees its own).
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "heft/transport/bus.h"
#include "heft/transport/dds_bus.h"
#include "tests/testing/key_values.h"
#include "tests/testing/spawn_self.h"
#include "tests/testing/test_paths.h"
#include "tests/transport/dds_test_util.h"


namespace heft::transport {
namespace {

using Clock = std::chrono::steady_clock;
using testing::PinCycloneToLoopback;
using testing::UniqueTopic;
using testing::WaitFor;

// A peer exits by itself after this long, whatever happens to its parent.
constexpr double kPeerLifetimeS = 20.0;

TopicQos StreamQos(int queue, double blocking_s) {
  TopicQos q;
  q.max_queued_samples = queue;
  q.max_blocking_s = blocking_s;
  return q;
}
TopicQos LatestQos() {
  TopicQos q;
  q.durability = Durability::kTransientLocal;
  q.history_depth = 1;
  return q;
}
const TopicQos kControlQos = LatestQos();

// The peer process's side, started by Peer below.
class PeerRole {
 public:
  explicit PeerRole(std::map<std::string, std::string> spec)
      : spec_(std::move(spec)), start_(Clock::now()), bus_(MakeDdsBus(std::stoi(spec_.at("domain")))) {
    control_ = bus_->CreateReader(spec_.at("prefix") + "_ctl", kControlQos);
  }

  void Run() {
    const std::string role = spec_.at("role");
    if (role == "echo") return Echo();
    if (role == "write") return WriteSequence();
    if (role == "publish_latest") return PublishLatest();
    if (role == "listen_keep_last") return ListenKeepLast();
    FAIL() << "unknown peer role " << role;
  }

 private:
  bool Expired() const { return std::chrono::duration<double>(Clock::now() - start_).count() > kPeerLifetimeS; }
  // Polls the control topic for a command addressed to this peer.
  bool Command(const std::string& wanted) {
    Sample s;
    while (control_->Take(&s, 0.0)) {
      if (s.key == spec_.at("id")) last_command_ = s.payload;
    }
    return last_command_ == wanted;
  }
  void WaitForCommand(const std::string& wanted) {
    while (!Command(wanted) && !Expired()) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }

  // Takes every ping and writes it back as a pong. With hold=<file> it takes
  // nothing until that file exists, so the parent's writer fills up (not a
  // DDS command: while a keep-all reader is full, Cyclone's receive thread
  // waits for room, and no other data reaches this process).
  //
  // Taking and writing run on two threads, as a service must do it: the
  // pong writer needs acknowledgements, which the receive thread only
  // handles while the ping reader has room.
  void Echo() {
    const TopicQos qos = StreamQos(std::stoi(spec_.at("queue")), 2.0);
    auto in = bus_->CreateReader(spec_.at("prefix") + "_ping", qos);
    auto out = bus_->CreateWriter(spec_.at("prefix") + "_pong", qos);
    // A pong written before the parent's reader matched would be lost.
    ASSERT_TRUE(WaitFor([&] { return out->matched_readers() > 0; }, 10.0));
    if (spec_.count("hold")) {
      while (!std::filesystem::exists(spec_.at("hold")) && !Expired()) {
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
    }
    std::mutex mu;
    std::condition_variable taken;
    std::deque<Sample> pending;
    std::atomic<bool> stop{false};
    std::thread taker([&] {
      Sample s;
      while (!stop.load()) {
        if (!in->Take(&s, 0.05)) continue;
        std::lock_guard<std::mutex> lock(mu);
        pending.push_back(std::move(s));
        taken.notify_one();
      }
    });
    while (!Command("stop") && !Expired()) {
      std::unique_lock<std::mutex> lock(mu);
      if (!taken.wait_for(lock, std::chrono::milliseconds(50), [&] { return !pending.empty(); })) continue;
      Sample s = std::move(pending.front());
      pending.pop_front();
      lock.unlock();
      while (!out->Write(s.key, s.payload) && !Expired()) {
      }
    }
    stop.store(true);
    taker.join();
  }

  // Writes values first..first+count-1 with key "w" once a reader matched.
  void WriteSequence() {
    auto out = bus_->CreateWriter(spec_.at("prefix") + "_pong", StreamQos(16, 2.0));
    ASSERT_TRUE(WaitFor([&] { return out->matched_readers() > 0; }, 10.0));
    const int first = std::stoi(spec_.at("first")), count = std::stoi(spec_.at("count"));
    for (int i = first; i < first + count; ++i) ASSERT_TRUE(out->Write("w", std::to_string(i)));
    WaitForCommand("stop");
  }

  // The param_server pattern: transient-local keep-last-1 per key, written
  // before anyone listens; then announces it is done on <prefix>_pong.
  void PublishLatest() {
    auto latest = bus_->CreateWriter(spec_.at("prefix") + "_ping", LatestQos());
    for (int v = 0; v < 5; ++v) {
      ASSERT_TRUE(latest->Write("ps", "version " + std::to_string(v)));
      ASSERT_TRUE(latest->Write("learner", "step " + std::to_string(v)));
    }
    auto ready = bus_->CreateWriter(spec_.at("prefix") + "_pong", LatestQos());
    ASSERT_TRUE(ready->Write("ready", "written"));
    WaitForCommand("stop");
  }

  // A keep-last reader on <prefix>_ping that takes nothing (the parent
  // stops this process with SIGSTOP: no acknowledgements either).
  void ListenKeepLast() {
    TopicQos qos;
    qos.history_depth = std::stoi(spec_.at("depth"));
    qos.max_blocking_s = 2.0;
    auto in = bus_->CreateReader(spec_.at("prefix") + "_ping", qos);
    WaitForCommand("stop");
  }

  std::map<std::string, std::string> spec_;
  Clock::time_point start_;
  std::unique_ptr<Bus> bus_;
  std::unique_ptr<Reader> control_;
  std::string last_command_;
};

TEST(DdsPeerProcess, ServesTheRoleItsParentTestGaveIt) {
  const char* spec = std::getenv("HEFT_DDS_PEER");
  if (spec == nullptr) GTEST_SKIP() << "runs only as the peer process of the DdsAcrossProcesses tests";
  PinCycloneToLoopback();
  PeerRole(heft::testing::ParseKeyValues(spec)).Run();  // "role=echo domain=50 prefix=p_123 id=a hold=1"
}

// A peer process: this binary with HEFT_DDS_PEER=<spec>. Reaped (killed if
// it is still running after 5 s) by the destructor.
class Peer {
 public:
  explicit Peer(const std::string& spec) : pid_(heft::testing::SpawnThisTestBinary("DdsPeerProcess.*", "HEFT_DDS_PEER", spec)) {}
  ~Peer() {
    if (pid_ > 0 && !Exited(5.0)) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status_, 0);
    }
  }
  bool started() const { return pid_ > 0; }
  int Signal(int sig) { return pid_ > 0 ? ::kill(pid_, sig) : -1; }
  // Waits up to timeout_s for the peer to exit; true if it has.
  bool Exited(double timeout_s) {
    if (pid_ <= 0) return true;
    const bool done = WaitFor([&] { return ::waitpid(pid_, &status_, WNOHANG) == pid_; }, timeout_s);
    if (done) pid_ = 0;
    return done;
  }
  bool succeeded() const { return pid_ == 0 && WIFEXITED(status_) && WEXITSTATUS(status_) == 0; }

 private:
  pid_t pid_ = -1;
  int status_ = 0;
};

class DdsAcrossProcesses : public ::testing::Test {
 protected:
  void Open(int domain, const std::string& name) {
    PinCycloneToLoopback();
    domain_ = domain;
    prefix_ = UniqueTopic(name);
    bus_ = MakeDdsBus(domain);
    control_ = bus_->CreateWriter(prefix_ + "_ctl", kControlQos);
  }
  std::string Spec(const std::string& role, const std::string& id, const std::string& extra = "") const {
    return fmt::format("role={} domain={} prefix={} id={} {}", role, domain_, prefix_, id, extra);
  }
  void Tell(const std::string& id, const std::string& command) { ASSERT_TRUE(control_->Write(id, command)); }
  // Tells the peer to stop and expects a clean exit.
  void Finish(Peer* peer, const std::string& id) {
    Tell(id, "stop");
    ASSERT_TRUE(peer->Exited(10.0)) << "peer " << id << " did not exit";
    EXPECT_TRUE(peer->succeeded()) << "peer " << id << " failed (its gtest output is above)";
  }

  int domain_ = 0;
  std::string prefix_;
  std::unique_ptr<Bus> bus_;
  std::unique_ptr<Writer> control_;
};

TEST_F(DdsAcrossProcesses, EchoReturnsEverySampleInOrderIncludingEightMegabyteOnes) {
  Open(testing::kDomainProcOrder, "proc_order");
  const TopicQos qos = StreamQos(16, 2.0);
  auto ping = bus_->CreateWriter(prefix_ + "_ping", qos);
  auto pong = bus_->CreateReader(prefix_ + "_pong", qos);
  Peer peer(Spec("echo", "echo", "queue=16"));
  ASSERT_TRUE(peer.started());
  ASSERT_TRUE(WaitFor([&] { return ping->matched_readers() > 0 && pong->matched_writers() > 0; }, 10.0));

  // 2000 small samples over 3 keys, then two 8 MB ones, both ways over UDP.
  constexpr int kCount = 2000;
  std::string large(8 << 20, '\0');
  for (size_t i = 0; i < large.size(); ++i) large[i] = static_cast<char>((i * 2654435761u) >> 13);
  std::thread producer([&] {
    for (int i = 0; i < kCount; ++i) EXPECT_TRUE(ping->Write("k" + std::to_string(i % 3), std::to_string(i)));
    EXPECT_TRUE(ping->Write("large", large));
    large[12345] ^= 1;
    EXPECT_TRUE(ping->Write("large", large));
  });
  std::map<std::string, std::vector<int>> got;
  std::vector<std::string> large_got;
  Sample s;
  int taken = 0;
  while (taken < kCount + 2 && pong->Take(&s, 5.0)) {
    ++taken;
    if (s.key == "large") {
      large_got.push_back(std::move(s.payload));
    } else {
      got[s.key].push_back(std::stoi(s.payload));
    }
  }
  producer.join();
  ASSERT_EQ(taken, kCount + 2);
  for (int k = 0; k < 3; ++k) {
    const auto& values = got["k" + std::to_string(k)];
    ASSERT_EQ(values.size(), static_cast<size_t>(kCount / 3 + (k < kCount % 3 ? 1 : 0)));
    for (size_t j = 0; j < values.size(); ++j) ASSERT_EQ(values[j], static_cast<int>(3 * j) + k);
  }
  ASSERT_EQ(large_got.size(), 2u);
  EXPECT_TRUE(large_got[1] == large);
  large[12345] ^= 1;
  EXPECT_TRUE(large_got[0] == large);
  Finish(&peer, "echo");
}

TEST_F(DdsAcrossProcesses, ARemoteReaderThatDoesNotTakePushesBackOnTheWriterAndLosesNothing) {
  Open(testing::kDomainProcBackPressure, "proc_back_pressure");
  const TopicQos qos = StreamQos(8, 0.3);
  auto ping = bus_->CreateWriter(prefix_ + "_ping", qos);
  auto pong = bus_->CreateReader(prefix_ + "_pong", StreamQos(64, 2.0));
  heft::testing::TempDir dir;
  const std::string go_file = dir.File("go");
  Peer peer(Spec("echo", "holder", "queue=8 hold=" + go_file));
  ASSERT_TRUE(peer.started());
  ASSERT_TRUE(WaitFor([&] { return ping->matched_readers() > 0 && pong->matched_writers() > 0; }, 10.0));

  int accepted = 0;
  double refused_after_s = 0;
  // 256 KiB samples, so the writer's own allowance of unacknowledged data
  // (WhcHigh, at most 500 kB) is a sample or two beyond the reader's 8.
  const std::string filler(256 << 10, 'x');
  for (int i = 0; i < 2000; ++i) {
    const auto t0 = Clock::now();
    if (!ping->Write("w", std::to_string(accepted) + ":" + filler)) {
      refused_after_s = std::chrono::duration<double>(Clock::now() - t0).count();
      break;
    }
    ++accepted;
  }
  ASSERT_GT(refused_after_s, 0.0) << "Write never reported back-pressure (" << accepted << " accepted)";
  EXPECT_GE(refused_after_s, 0.8 * qos.max_blocking_s);
  // Measured 9-23. ~270 would mean the peer queues in Cyclone's delivery
  // queue (asynchronous delivery), which the configs must not turn on.
  EXPECT_LE(accepted, 64);

  // Let the peer take: every accepted sample comes back, in order, and new
  // writes go through again.
  std::ofstream(go_file) << "go";
  Sample s;
  for (int i = 0; i < accepted; ++i) {
    ASSERT_TRUE(pong->Take(&s, 5.0)) << "sample " << i << " of " << accepted << " lost";
    ASSERT_EQ(s.payload.substr(0, s.payload.find(':')), std::to_string(i));
  }
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(ping->Write("w", "again" + std::to_string(i)));
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(pong->Take(&s, 5.0));
    EXPECT_EQ(s.payload, "again" + std::to_string(i));
  }
  EXPECT_FALSE(pong->Take(&s, 0.2));
  Finish(&peer, "holder");
}

// The labeler farm's grants and revocations: a stopped worker (SIGSTOP: it
// neither takes nor acknowledges) must not hold up the coordinator's
// reliable keep-last writes, which it would on keep-all (the test above).
TEST_F(DdsAcrossProcesses, AStoppedRemoteKeepLastReaderNeverBlocksTheWriter) {
  Open(testing::kDomainProcKeepLastStalled, "proc_keep_last_stalled");
  TopicQos qos;
  qos.history_depth = 4;
  // A write that waited for the stopped reader would block this long (and
  // be refused); the bound below is half of it, a margin that a loaded
  // 2-core machine's stalls stay far inside.
  qos.max_blocking_s = 10.0;
  auto ping = bus_->CreateWriter(prefix_ + "_ping", qos);
  Peer peer(Spec("listen_keep_last", "stalled", "depth=4"));
  ASSERT_TRUE(peer.started());
  ASSERT_TRUE(WaitFor([&] { return ping->matched_readers() > 0; }, 10.0));
  ASSERT_EQ(peer.Signal(SIGSTOP), 0);
  // 2 MB over two keys, far past Cyclone's WhcHigh (<= 500 kB), in 1 kB samples.
  const std::string filler(1 << 10, 'x');
  double slowest_s = 0;
  for (int i = 0; i < 2000; ++i) {
    const auto t0 = Clock::now();
    ASSERT_TRUE(ping->Write(i % 2 ? "a" : "b", std::to_string(i) + ":" + filler)) << "write " << i << " refused";
    slowest_s = std::max(slowest_s, std::chrono::duration<double>(Clock::now() - t0).count());
  }
  EXPECT_LT(slowest_s, 5.0) << "a write waited for the stopped reader";
  ASSERT_EQ(peer.Signal(SIGCONT), 0);
  Finish(&peer, "stalled");
}

TEST_F(DdsAcrossProcesses, LateJoinerGetsTheLatestPerKeyFromAnotherProcess) {
  Open(testing::kDomainProcLateJoiner, "proc_late_joiner");
  Peer peer(Spec("publish_latest", "ps"));
  ASSERT_TRUE(peer.started());
  auto ready = bus_->CreateReader(prefix_ + "_pong", LatestQos());
  Sample s;
  ASSERT_TRUE(ready->Take(&s, 10.0));
  ASSERT_EQ(s.key, "ready");

  auto late = bus_->CreateReader(prefix_ + "_ping", LatestQos());
  std::map<std::string, std::vector<std::string>> got;
  for (int i = 0; i < 2 && late->Take(&s, 5.0); ++i) got[s.key].push_back(s.payload);
  while (late->Take(&s, 0.3)) got[s.key].push_back(s.payload);
  EXPECT_EQ(got["ps"], std::vector<std::string>{"version 4"});
  EXPECT_EQ(got["learner"], std::vector<std::string>{"step 4"});
  EXPECT_EQ(got.size(), 2u);
  Finish(&peer, "ps");
}

TEST_F(DdsAcrossProcesses, ReaderKeepsWorkingWhenTheWriterProcessRestarts) {
  Open(testing::kDomainProcWriterReplaced, "proc_restart");
  auto pong = bus_->CreateReader(prefix_ + "_pong", StreamQos(16, 2.0));
  Sample s;
  for (int run = 0; run < 2; ++run) {
    const std::string id = "writer" + std::to_string(run);
    Peer peer(Spec("write", id, fmt::format("first={} count=10", 10 * run)));
    ASSERT_TRUE(peer.started());
    for (int i = 0; i < 10; ++i) {
      ASSERT_TRUE(pong->Take(&s, 10.0)) << "run " << run << " sample " << i;
      EXPECT_EQ(s.payload, std::to_string(10 * run + i));
    }
    Finish(&peer, id);
    ASSERT_TRUE(WaitFor([&] { return pong->matched_writers() == 0; }, 5.0)) << "run " << run;
    EXPECT_FALSE(pong->Take(&s, 0.05));
  }
}

}  // namespace
}  // namespace heft::transport
