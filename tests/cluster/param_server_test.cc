#include "heft/cluster/param_server.h"

#include <atomic>
#include <chrono>
#include <filesystem>
#include <functional>
#include <thread>

#include <gtest/gtest.h>

#include "heft/cluster/param_client.h"
#include "heft/common/checksum.h"
#include "heft/transport/memory_bus.h"
#include "heft/transport/topics.h"
#include "tests/cluster/param_test_util.h"
#include "tests/testing/test_paths.h"

namespace heft::cluster {
namespace {

namespace fs = std::filesystem;
using testing::ErrorOf;
using testing::FlipByte;
using testing::MakeCheckpointBlob;
using Versions = std::vector<int64_t>;

constexpr int kChunkBytes = 64 * 1024;
// Test budget for anything that should take milliseconds.
constexpr double kPatienceS = 5.0;

ParamServerConfig TestConfig() {
  ParamServerConfig c;
  c.set_keep_versions(3);
  c.set_chunk_bytes(kChunkBytes);
  c.set_heartbeat_period_s(0.05);
  c.set_upload_timeout_s(0.3);
  return c;
}

// Polls `server` until `done` holds; false if kPatienceS passes first.
bool PollUntil(ParamServer& server, const std::function<bool()>& done) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(kPatienceS);
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    server.Poll(0.01);
  }
  return true;
}

// Waits (without polling: a RunningServer polls itself) until `done` holds; false after timeout_s.
bool PollUntilTrue(const std::function<bool()>& done, double timeout_s = kPatienceS) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

// A server polled by its own thread, as services/param_server runs it.
class RunningServer {
 public:
  RunningServer(transport::Bus& bus, const std::string& dir, const ParamServerConfig& config = TestConfig())
      : server_(bus, config, dir, "param_server-test"), thread_([this] { server_.Run(stop_); }) {}
  ~RunningServer() {
    stop_ = true;
    thread_.join();
  }
  ParamServer& server() { return server_; }

 private:
  ParamServer server_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
};

// Writes `blob` to the upload topic as the learner would, with knobs to break it.
struct RawUpload {
  RawUpload(int64_t v, uint64_t n) : version(v), nonce(n) {}
  int64_t version = 1;
  uint64_t nonce = 1;
  int chunk_bytes = kChunkBytes;
  std::optional<uint32_t> crc32;  // default: the blob's
  int skip_index = -1;            // a chunk never sent
  int repeat_index = -1;          // a chunk sent twice (a duplicate delivery)
};
RawUpload WithCrc(RawUpload u, uint32_t crc32) {
  u.crc32 = crc32;
  return u;
}
RawUpload Skipping(RawUpload u, int index) {
  u.skip_index = index;
  return u;
}
void WriteUpload(transport::Writer& writer, const std::string& blob, const RawUpload& u) {
  const int count = static_cast<int>((blob.size() + u.chunk_bytes - 1) / u.chunk_bytes);
  for (int i = 0; i < count; ++i) {
    if (i == u.skip_index) continue;
    ParamChunk c;
    c.set_nonce(u.nonce);
    c.set_version(u.version);
    c.set_index(i);
    c.set_count(count);
    c.set_total_bytes(blob.size());
    c.set_crc32(u.crc32.value_or(Crc32(blob)));
    c.set_data(blob.substr(static_cast<size_t>(i) * u.chunk_bytes, u.chunk_bytes));
    ASSERT_TRUE(writer.Write("learner", c.SerializeAsString()));
    if (i == u.repeat_index) {
      ASSERT_TRUE(writer.Write("learner", c.SerializeAsString()));
    }
  }
}

// Sends a request and collects the reply chunks of its nonce (the server is polled here).
std::vector<ParamChunk> RawRequest(transport::Bus& bus, ParamServer& server, int64_t version, uint64_t nonce) {
  auto requests = bus.CreateWriter(transport::kParamRequestTopic, transport::ParamTransferQos());
  auto replies = bus.CreateReader(transport::kParamBlobTopic, transport::ParamTransferQos());
  EXPECT_TRUE(requests->Write("worker-7", testing::RequestBytes("worker-7", version, nonce)));
  std::vector<ParamChunk> chunks;
  PollUntil(server, [&] {
    transport::Sample s;
    while (replies->Take(&s, 0)) {
      ParamChunk c;
      EXPECT_TRUE(c.ParseFromString(s.payload));
      EXPECT_EQ(s.key, "worker-7");
      chunks.push_back(c);
    }
    return !chunks.empty() && static_cast<int>(chunks.size()) == chunks.front().count();
  });
  return chunks;
}

TEST(ParamServer, AnUploadIsStoredAnnouncedAndFetchedBackInChunks) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  RunningServer running(*bus, tmp.File("params"));
  const std::string blob = MakeCheckpointBlob(42, 800 * 1000, 7);  // ~3.2 MB: 13 upload and 49 reply chunks
  ParamClient learner(*bus, "learner");
  ASSERT_TRUE(learner.Upload(1, blob, 256 * 1024)) << learner.last_error();

  ParamClient worker(*bus, "worker-0");
  const auto a = worker.Latest(kPatienceS);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->version(), 1);
  EXPECT_EQ(a->size_bytes(), blob.size());
  EXPECT_EQ(a->crc32(), Crc32(blob));
  EXPECT_EQ(a->phase(), config::TrainConfig::STUDENT);
  EXPECT_EQ(a->iteration(), 42);
  EXPECT_EQ(a->frames(), 42000);
  EXPECT_EQ(a->robot(), "g1");
  EXPECT_EQ(Versions(a->stored_versions().begin(), a->stored_versions().end()), Versions{1});

  EXPECT_EQ(worker.Fetch(1, kPatienceS), blob) << worker.last_error();
  int64_t fetched = 0;
  EXPECT_EQ(worker.Fetch(0, kPatienceS, &fetched), blob) << worker.last_error();
  EXPECT_EQ(fetched, 1);
  // The server counts a request after its last reply chunk is written,
  // which can be after the client has the blob: wait for the count.
  for (int i = 0; i < 100 && running.server().stats().requests_served < 2; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  const ParamServerStats s = running.server().stats();
  EXPECT_EQ(s.uploads_accepted, 1);
  EXPECT_EQ(s.uploads_rejected, 0);
  EXPECT_EQ(s.requests_served, 2);
  EXPECT_TRUE(fs::exists(tmp.File("params/v0000000001.ckpt")));
}

TEST(ParamServer, RepliesInChunksOfChunkBytesEchoingRequesterAndNonce) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  ParamServer server(*bus, TestConfig(), tmp.File("params"), "ps");
  auto uploads = bus->CreateWriter(transport::kParamUploadTopic, transport::ParamTransferQos());
  const std::string blob = MakeCheckpointBlob(3, 100 * 1000, 1);  // ~400 KB
  WriteUpload(*uploads, blob, RawUpload(1, 1));
  ASSERT_TRUE(PollUntil(server, [&] { return server.latest_version() == 1; }));

  const std::vector<ParamChunk> chunks = RawRequest(*bus, server, 1, 0xABCD);
  const size_t expected = (blob.size() + kChunkBytes - 1) / kChunkBytes;
  ASSERT_EQ(chunks.size(), expected);
  std::string joined;
  for (size_t i = 0; i < chunks.size(); ++i) {
    EXPECT_EQ(chunks[i].requester(), "worker-7");
    EXPECT_EQ(chunks[i].nonce(), 0xABCDu);
    EXPECT_EQ(chunks[i].version(), 1);
    EXPECT_EQ(chunks[i].index(), static_cast<int>(i));
    EXPECT_EQ(chunks[i].total_bytes(), blob.size());
    EXPECT_EQ(chunks[i].crc32(), Crc32(blob));
    EXPECT_FALSE(chunks[i].has_error());
    EXPECT_LE(chunks[i].data().size(), static_cast<size_t>(kChunkBytes));
    joined += chunks[i].data();
  }
  EXPECT_EQ(joined, blob);
}

TEST(ParamServer, ALateJoiningClientGetsTheAnnouncement) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  ParamServer server(*bus, TestConfig(), tmp.File("params"), "ps");
  {
    ParamClient learner(*bus, "learner");
    ASSERT_TRUE(learner.Upload(1, MakeCheckpointBlob(1, 1000, 1), kChunkBytes));
    ASSERT_TRUE(learner.Upload(2, MakeCheckpointBlob(2, 1000, 2), kChunkBytes));
  }
  ASSERT_TRUE(PollUntil(server, [&] { return server.latest_version() == 2; }));
  // Joins after both announcements: transient-local keep-last-1 hands it the latest only.
  ParamClient late(*bus, "worker-late");
  const auto a = late.Latest(kPatienceS);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->version(), 2);
  EXPECT_EQ(Versions(a->stored_versions().begin(), a->stored_versions().end()), (Versions{1, 2}));
}

TEST(ParamServer, BadUploadsAreRejectedAndCountedWhileAGoodOneSucceeds) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  ParamServer server(*bus, TestConfig(), tmp.File("params"), "ps");
  auto uploads = bus->CreateWriter(transport::kParamUploadTopic, transport::ParamTransferQos());
  const std::string blob = MakeCheckpointBlob(5, 50 * 1000, 5);  // ~200 KB: 4 chunks
  auto rejected = [&](int64_t n) { return [&server, n] { return server.stats().uploads_rejected == n; }; };

  // A CRC-32 that does not match the bytes.
  WriteUpload(*uploads, blob, WithCrc(RawUpload(1, 10), Crc32(blob) ^ 1u));
  ASSERT_TRUE(PollUntil(server, rejected(1)));
  EXPECT_NE(server.stats().last_rejection.find("CRC-32"), std::string::npos) << server.stats().last_rejection;
  // Bytes with a right CRC that are no checkpoint.
  WriteUpload(*uploads, std::string(100 * 1000, 'x'), RawUpload(1, 11));
  ASSERT_TRUE(PollUntil(server, rejected(2)));
  EXPECT_NE(server.stats().last_rejection.find("not a heft checkpoint"), std::string::npos);
  // A payload that is no ParamChunk at all.
  ASSERT_TRUE(uploads->Write("learner", "\xff\xff garbage"));
  ASSERT_TRUE(PollUntil(server, [&] { return server.stats().bad_messages == 1; }));
  // A chunk that never comes: dropped after upload_timeout_s.
  WriteUpload(*uploads, blob, Skipping(RawUpload(1, 12), 2));
  ASSERT_TRUE(PollUntil(server, rejected(3)));
  EXPECT_EQ(server.stats().uploads_timed_out, 1);
  EXPECT_NE(server.stats().last_rejection.find("timed out with 3 of 4 chunks"), std::string::npos)
      << server.stats().last_rejection;
  EXPECT_EQ(server.latest_version(), 0);

  // A good upload still goes through, a duplicated chunk notwithstanding...
  RawUpload good(2, 13);
  good.repeat_index = 1;
  WriteUpload(*uploads, blob, good);
  ASSERT_TRUE(PollUntil(server, [&] { return server.latest_version() == 2; }));
  // ...and an older or equal version after it is refused, leaving the store as it was.
  WriteUpload(*uploads, MakeCheckpointBlob(6, 1000, 6), RawUpload(2, 14));
  ASSERT_TRUE(PollUntil(server, rejected(4)));
  EXPECT_NE(server.stats().last_rejection.find("not newer than the latest stored version 2"), std::string::npos);
  WriteUpload(*uploads, MakeCheckpointBlob(6, 1000, 6), RawUpload(1, 15));
  ASSERT_TRUE(PollUntil(server, rejected(5)));

  const ParamServerStats s = server.stats();
  EXPECT_EQ(s.uploads_accepted, 1);
  EXPECT_EQ(s.uploads_rejected, 5);
  EXPECT_EQ(server.store().Versions(), Versions{2});
  ParamClient worker(*bus, "worker");
  const auto a = worker.Latest(kPatienceS);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->version(), 2);
  EXPECT_EQ(a->iteration(), 5);
  // Nothing of the refused uploads lingers.
  EXPECT_EQ(s.uploads_pending, 0);
}

TEST(ParamServer, IncompleteUploadsHoldBoundedMemory) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  ParamServerConfig config = TestConfig();
  config.set_max_pending_uploads(2);
  config.set_max_upload_bytes(1 << 20);
  ParamServer server(*bus, config, tmp.File("params"), "ps");
  auto uploads = bus->CreateWriter(transport::kParamUploadTopic, transport::ParamTransferQos());
  const std::string blob = MakeCheckpointBlob(1, 50 * 1000, 1);  // 4 chunks
  // Three uploads stuck after their first chunk: the one idle longest makes room for the third.
  for (uint64_t nonce : {1, 2, 3}) {
    ParamChunk c;
    c.set_nonce(nonce);
    c.set_version(static_cast<int64_t>(nonce));
    c.set_index(0);
    c.set_count(4);
    c.set_total_bytes(blob.size());
    c.set_crc32(Crc32(blob));
    c.set_data(blob.substr(0, kChunkBytes));
    ASSERT_TRUE(uploads->Write("learner", c.SerializeAsString()));
    ASSERT_EQ(server.Poll(kPatienceS), 1);  // the chunk, once the receive thread has queued it
  }
  ParamServerStats s = server.stats();
  EXPECT_EQ(s.uploads_pending, 2);
  EXPECT_EQ(s.uploads_rejected, 1);
  EXPECT_NE(s.last_rejection.find("evicted"), std::string::npos) << s.last_rejection;
  // An upload announcing more than max_upload_bytes is refused at its first chunk.
  ParamChunk big;
  big.set_nonce(4);
  big.set_version(4);
  big.set_index(0);
  big.set_count(3);
  big.set_total_bytes(3 << 20);
  big.set_data("x");
  ASSERT_TRUE(uploads->Write("learner", big.SerializeAsString()));
  ASSERT_TRUE(PollUntil(server, [&] { return server.stats().uploads_rejected == 2; }));
  EXPECT_NE(server.stats().last_rejection.find("exceeds max_upload_bytes"), std::string::npos);
  // The stuck ones time out.
  ASSERT_TRUE(PollUntil(server, [&] { return server.stats().uploads_pending == 0; }));
  s = server.stats();
  EXPECT_EQ(s.uploads_timed_out, 2);
  EXPECT_EQ(s.uploads_rejected, 4);
  EXPECT_EQ(server.latest_version(), 0);
}

TEST(ParamServer, ARequestForAnUnknownVersionGetsAnErrorReply) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  ParamServer server(*bus, TestConfig(), tmp.File("params"), "ps");
  std::vector<ParamChunk> reply = RawRequest(*bus, server, 0, 5);
  ASSERT_EQ(reply.size(), 1u);
  EXPECT_NE(reply[0].error().find("no version stored"), std::string::npos) << reply[0].error();

  auto uploads = bus->CreateWriter(transport::kParamUploadTopic, transport::ParamTransferQos());
  WriteUpload(*uploads, MakeCheckpointBlob(1, 1000, 1), RawUpload(1, 1));
  ASSERT_TRUE(PollUntil(server, [&] { return server.latest_version() == 1; }));
  reply = RawRequest(*bus, server, 7, 6);
  ASSERT_EQ(reply.size(), 1u);
  EXPECT_EQ(reply[0].nonce(), 6u);
  EXPECT_EQ(reply[0].requester(), "worker-7");
  EXPECT_EQ(reply[0].version(), 7);
  EXPECT_FALSE(reply[0].has_data());
  EXPECT_NE(reply[0].error().find("version 7 is not stored"), std::string::npos) << reply[0].error();
  EXPECT_EQ(server.stats().requests_failed, 2);
}

TEST(ParamServer, AClientFetchOfAnUnknownVersionGetsTheServersError) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  RunningServer running(*bus, tmp.File("params"));
  ParamClient worker(*bus, "worker");
  EXPECT_FALSE(worker.Fetch(3, kPatienceS));
  // Answered with the server's error rather than left to time out.
  EXPECT_NE(worker.last_error().find("version 3 is not stored"), std::string::npos) << worker.last_error();
}

TEST(ParamServer, ARestartedServerOnTheSameDirectoryAnnouncesItsLatestAgain) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  const std::string blob2 = MakeCheckpointBlob(2, 20 * 1000, 2);
  {
    ParamServer server(*bus, TestConfig(), tmp.File("params"), "ps");
    ParamClient learner(*bus, "learner");
    ASSERT_TRUE(learner.Upload(1, MakeCheckpointBlob(1, 1000, 1), kChunkBytes));
    ASSERT_TRUE(learner.Upload(2, blob2, kChunkBytes));
    ASSERT_TRUE(PollUntil(server, [&] { return server.latest_version() == 2; }));
  }
  // The old server's announcement went with it.
  ParamClient before(*bus, "worker-before");
  EXPECT_FALSE(before.Latest(0.05));

  RunningServer restarted(*bus, tmp.File("params"));
  ParamClient worker(*bus, "worker");
  const auto a = worker.Latest(kPatienceS);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->version(), 2);
  EXPECT_EQ(a->size_bytes(), blob2.size());
  EXPECT_EQ(a->iteration(), 2);
  EXPECT_EQ(Versions(a->stored_versions().begin(), a->stored_versions().end()), (Versions{1, 2}));
  EXPECT_EQ(worker.Fetch(2, kPatienceS), blob2) << worker.last_error();
  // And it goes on from there: the next version is accepted, an old one is not.
  ParamClient learner(*bus, "learner");
  ASSERT_TRUE(learner.Upload(3, MakeCheckpointBlob(3, 1000, 3), kChunkBytes));
  ASSERT_TRUE(learner.Upload(2, MakeCheckpointBlob(2, 1000, 22), kChunkBytes));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(kPatienceS);
  while (restarted.server().stats().uploads_rejected < 1 && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  EXPECT_EQ(restarted.server().stats().uploads_accepted, 1);
  EXPECT_EQ(restarted.server().stats().uploads_rejected, 1);
  EXPECT_EQ(restarted.server().latest_version(), 3);
}

TEST(ParamServer, AVersionCorruptedOnDiskIsNotServedAndTheNextOlderIsAnnounced) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  ParamServer server(*bus, TestConfig(), tmp.File("params"), "ps");
  ParamClient learner(*bus, "learner");
  ASSERT_TRUE(learner.Upload(1, MakeCheckpointBlob(1, 1000, 1), kChunkBytes));
  ASSERT_TRUE(learner.Upload(2, MakeCheckpointBlob(2, 1000, 2), kChunkBytes));
  ASSERT_TRUE(PollUntil(server, [&] { return server.latest_version() == 2; }));
  ParamClient worker(*bus, "worker");
  ASSERT_EQ(worker.Latest(kPatienceS)->version(), 2);

  FlipByte(server.store().PathFor(2), 64);
  const std::vector<ParamChunk> reply = RawRequest(*bus, server, 2, 9);
  ASSERT_EQ(reply.size(), 1u);
  EXPECT_NE(reply[0].error().find("checksum mismatch"), std::string::npos) << reply[0].error();
  EXPECT_TRUE(fs::exists(tmp.File("params/corrupt/v0000000002.ckpt")));
  const auto a = worker.Latest(kPatienceS);
  ASSERT_TRUE(a);
  EXPECT_EQ(a->version(), 1);
  EXPECT_EQ(Versions(a->stored_versions().begin(), a->stored_versions().end()), Versions{1});
}

TEST(ParamServer, HeartbeatsOnTheStatusTopic) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  auto status = bus->CreateReader(transport::kStatusTopic, transport::StatusQos());
  ParamServer server(*bus, TestConfig(), tmp.File("params"), "ps-1");
  auto next_beat = [&] {
    Heartbeat h;
    transport::Sample s;
    PollUntil(server, [&] { return status->Take(&s, 0); });
    EXPECT_EQ(s.key, "ps-1");
    EXPECT_TRUE(h.ParseFromString(s.payload));
    return h;
  };
  Heartbeat h = next_beat();
  EXPECT_EQ(h.id(), "ps-1");
  EXPECT_EQ(h.role(), Heartbeat::PARAM_SERVER);
  EXPECT_EQ(h.version(), 0);
  ParamClient learner(*bus, "learner");
  ASSERT_TRUE(learner.Upload(4, MakeCheckpointBlob(4, 1000, 4), kChunkBytes));
  ASSERT_TRUE(PollUntil(server, [&] { return server.latest_version() == 4; }));
  h = next_beat();
  EXPECT_EQ(h.version(), 4);
  EXPECT_NE(h.message().find("uploads_accepted=1"), std::string::npos) << h.message();
  EXPECT_NE(h.message().find("stored=[4]"), std::string::npos) << h.message();
}

TEST(ParamServer, RejectsAnInvalidConfigNamingTheField) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  ParamServerConfig c = TestConfig();
  c.set_chunk_bytes(0);
  const std::string msg = ErrorOf([&] { ParamServer server(*bus, c, tmp.File("params"), "ps"); });
  EXPECT_NE(msg.find("field param_server.chunk_bytes: 0: must be >= 1"), std::string::npos) << msg;
}

TEST(ParamClient, FetchAsksAgainWhenARequestGoesUnansweredOrTheReplyIsCorrupt) {
  auto bus = transport::MakeMemoryBus();
  const std::string blob = MakeCheckpointBlob(8, 30 * 1000, 8);
  // A stand-in server: ignores the first request, corrupts the reply to the second, answers the third.
  auto requests = bus->CreateReader(transport::kParamRequestTopic, transport::ParamTransferQos());
  auto replies = bus->CreateWriter(transport::kParamBlobTopic, transport::ParamTransferQos());
  std::vector<uint64_t> nonces;
  std::thread fake([&] {
    transport::Sample s;
    while (nonces.size() < 3 && requests->Take(&s, kPatienceS)) {
      ParamRequest r;
      ASSERT_TRUE(r.ParseFromString(s.payload));
      nonces.push_back(r.nonce());
      if (nonces.size() == 1) continue;
      ParamChunk c;
      c.set_requester(r.requester());
      c.set_nonce(r.nonce());
      c.set_version(8);
      c.set_index(0);
      c.set_count(1);
      c.set_total_bytes(blob.size());
      c.set_crc32(Crc32(blob));
      c.set_data(blob);
      if (nonces.size() == 2) (*c.mutable_data())[100] ^= 1;
      ASSERT_TRUE(replies->Write(r.requester(), c.SerializeAsString()));
    }
  });
  ParamClient worker(*bus, "worker");
  worker.set_request_retry_s(0.1);
  int64_t fetched = 0;
  const auto got = worker.Fetch(8, kPatienceS, &fetched);
  fake.join();
  EXPECT_EQ(got, blob) << worker.last_error();
  EXPECT_EQ(fetched, 8);
  ASSERT_EQ(nonces.size(), 3u);
  EXPECT_NE(nonces[0], nonces[1]);
  EXPECT_NE(nonces[1], nonces[2]);
}

TEST(ParamClient, UploadReturnsFalseWhenBackPressureOutlastsTheWriter) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  // A reader of the upload topic that never takes: its queue (ParamTransferQos: 64 samples) fills. (A
  // server drains the topic into memory on its receive thread, polled or not: the next test.)
  auto stalled = bus->CreateReader(transport::kParamUploadTopic, transport::ParamTransferQos());
  ParamClient learner(*bus, "learner");
  const std::string blob = MakeCheckpointBlob(1, 70 * 1024, 1);  // ~70 chunks of 4 KiB
  EXPECT_FALSE(learner.Upload(1, blob, 4096));
  EXPECT_NE(learner.last_error().find("back-pressure"), std::string::npos) << learner.last_error();
  EXPECT_THROW(learner.Upload(1, blob, 0), Error);
}

// A requester that does not read its replies holds the server in a blob
// write for up to max_blocking_s (2 s) per request. Its receive thread
// keeps draining the upload topic meanwhile: a learner whose writer gives
// up after 0.5 s of back-pressure still uploads a version of 200 chunks,
// which is stored once the held-up replies end.
TEST(ParamServer, ARequesterThatDoesNotReadDoesNotHoldOffTheLearnersUpload) {
  testing::TempDir tmp;
  auto bus = transport::MakeMemoryBus();
  ParamServerConfig config = TestConfig();
  config.set_chunk_bytes(1024);
  config.set_upload_timeout_s(30.0);  // the held-up replies must not time the upload out either
  RunningServer running(*bus, tmp.File("params"), config);
  ParamClient learner(*bus, "learner");
  const std::string v1 = MakeCheckpointBlob(1, 50 * 1024, 1);  // ~200 reply chunks of 1 KiB
  ASSERT_TRUE(learner.Upload(1, v1, 64 * 1024)) << learner.last_error();
  ASSERT_TRUE(PollUntilTrue([&] { return running.server().stats().uploads_accepted == 1; }));

  // The stalled requester: asks three times for version 1, takes nothing.
  auto stalled_replies = bus->CreateReader(transport::kParamBlobTopic, transport::ParamTransferQos());
  auto requests = bus->CreateWriter(transport::kParamRequestTopic, transport::ParamTransferQos());
  for (uint64_t nonce = 1; nonce <= 3; ++nonce) {
    ASSERT_TRUE(requests->Write("stalled-worker", testing::RequestBytes("stalled-worker", 1, nonce)));
  }
  // Let the server start the first reply (if it has not yet, the upload below only gets easier).
  std::this_thread::sleep_for(std::chrono::milliseconds(200));

  transport::TopicQos impatient = transport::ParamTransferQos();
  impatient.max_blocking_s = 0.5;
  auto upload = bus->CreateWriter(transport::kParamUploadTopic, impatient);
  const std::string v2 = MakeCheckpointBlob(2, 50 * 1024, 2);
  RawUpload u(2, 99);
  u.chunk_bytes = 1024;
  WriteUpload(*upload, v2, u);  // asserts that every chunk's write succeeds
  // (The count goes up after the version is stored: wait for the count.)
  EXPECT_TRUE(PollUntilTrue([&] { return running.server().stats().uploads_accepted == 2; }, 20.0));
  EXPECT_EQ(running.server().latest_version(), 2);
  EXPECT_GE(running.server().stats().replies_abandoned, 1);
  // The stalled requester's three asks: one served (held up, abandoned) at a time; of those that waited
  // behind it, a newer ask replaced an older one, so no more than two replies were ever held up.
  auto accounted = [&] {
    const ParamServerStats s = running.server().stats();
    return s.replies_abandoned + s.requests_superseded + s.requests_served;
  };
  EXPECT_TRUE(PollUntilTrue([&] { return accounted() == 3; }, 20.0)) << accounted();
  EXPECT_LE(running.server().stats().replies_abandoned, 2);
  EXPECT_GE(running.server().stats().requests_superseded, 1);
}

}  // namespace
}  // namespace heft::cluster
