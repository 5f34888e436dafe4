#include "heft/cluster/param_client.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <random>
#include <thread>

#include "heft/cluster/service_identity.h"
#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/rl/checkpoint.h"
#include "heft/transport/topics.h"

namespace heft::cluster {
namespace {

using Clock = std::chrono::steady_clock;
constexpr const char* kLogger = "param_client";
// How often a client re-checks whether its peer has been discovered.
constexpr auto kMatchPoll = std::chrono::milliseconds(5);

double SecondsUntil(Clock::time_point t) { return std::chrono::duration<double>(t - Clock::now()).count(); }

Clock::time_point After(double seconds) {
  return Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(seconds));
}

// Waits until `matched` holds or `deadline` passes; returns whether it holds.
template <typename F>
bool WaitFor(F matched, Clock::time_point deadline) {
  while (!matched()) {
    if (Clock::now() >= deadline) return false;
    std::this_thread::sleep_for(kMatchPoll);
  }
  return true;
}

// One reply being assembled: the pieces of the chunks of one nonce.
struct Reply {
  int64_t version = 0;
  int32_t count = 0;
  uint64_t total_bytes = 0;
  uint32_t crc32 = 0;
  uint64_t bytes = 0;
  std::map<int32_t, std::string> pieces;
};

}  // namespace

ParamClient::ParamClient(transport::Bus& bus, std::string requester_id)
    : bus_(bus), requester_id_(std::move(requester_id)) {
  announce_reader_ = bus_.CreateReader(transport::kParamAnnounceTopic, transport::ParamAnnounceQos());
  request_writer_ = bus_.CreateWriter(transport::kParamRequestTopic, transport::ParamTransferQos());
  upload_writer_ = bus_.CreateWriter(transport::kParamUploadTopic, transport::ParamTransferQos());
  // Nonces only need to differ between requests and processes, not to be reproducible.
  std::random_device rd;
  nonce_rng_.Seed((static_cast<uint64_t>(rd()) << 32) ^ rd(), static_cast<uint64_t>(WallTime() * 1e6));
}

ParamClient::~ParamClient() = default;

uint64_t ParamClient::NewNonce() { return nonce_rng_.NextU64(); }

std::optional<ParamAnnouncement> ParamClient::Latest(double wait_s) {
  transport::Sample sample;
  double wait = latest_ ? 0.0 : wait_s;
  while (announce_reader_->Take(&sample, wait)) {
    ParamAnnouncement a;
    if (!a.ParseFromString(sample.payload)) {
      GetLogger(kLogger)->warn("{}: {}: dropped a payload that is not a ParamAnnouncement", requester_id_,
                               transport::kParamAnnounceTopic);
      continue;
    }
    // The last one received is the server's word, even if lower (a store that was wiped).
    latest_ = std::move(a);
    wait = 0.0;
  }
  return latest_;
}

std::optional<std::string> ParamClient::Fetch(int64_t version, double timeout_s, int64_t* fetched_version) {
  auto log = GetLogger(kLogger);
  const auto deadline = After(timeout_s);
  // The reply reader lives for this fetch only: an idle keep-all reader would fill up with other clients'
  // replies and hold the server's writer back.
  auto blob_reader = bus_.CreateReader(transport::kParamBlobTopic, transport::ParamTransferQos());
  // A request sent before the server's reader matched, or a reply before ours did, would be lost.
  if (!WaitFor([&] { return request_writer_->matched_readers() > 0 && blob_reader->matched_writers() > 0; },
               deadline)) {
    last_error_ = fmt::format("version {}: no param_server matched within {} s", version, timeout_s);
    return std::nullopt;
  }

  uint64_t nonce = 0;
  Reply reply;
  Clock::time_point ask_again;
  auto ask = [&] {
    nonce = NewNonce();
    reply = Reply{};
    ParamRequest request;
    request.set_requester(requester_id_);
    request.set_version(version);
    request.set_nonce(nonce);
    if (!request_writer_->Write(requester_id_, request.SerializeAsString())) {
      log->warn("{}: request of version {} not sent (back-pressure)", requester_id_, version);
    }
    ask_again = After(request_retry_s_);
  };
  auto restart = [&](const std::string& why) {
    log->warn("{}: reply for version {}: {}; asking again", requester_id_, version, why);
    ask();
  };

  ask();
  transport::Sample sample;
  while (Clock::now() < deadline) {
    if (Clock::now() >= ask_again) {
      log->debug("{}: no reply for version {} within {} s; asking again", requester_id_, version, request_retry_s_);
      ask();
    }
    const double wait_s = std::max(0.0, std::min(SecondsUntil(deadline), SecondsUntil(ask_again)));
    if (!blob_reader->Take(&sample, wait_s)) continue;
    ParamChunk chunk;
    if (!chunk.ParseFromString(sample.payload)) continue;
    if (chunk.requester() != requester_id_ || chunk.nonce() != nonce) continue;  // another request's reply
    ask_again = After(request_retry_s_);
    if (chunk.has_error()) {
      last_error_ = chunk.error();
      return std::nullopt;
    }
    if (reply.count == 0) {
      reply.version = chunk.version();
      reply.count = chunk.count();
      reply.total_bytes = chunk.total_bytes();
      reply.crc32 = chunk.crc32();
    }
    if ((version != 0 && chunk.version() != version) || chunk.version() != reply.version ||
        chunk.count() != reply.count || chunk.total_bytes() != reply.total_bytes || chunk.crc32() != reply.crc32 ||
        chunk.index() < 0 || chunk.index() >= chunk.count()) {
      restart(fmt::format("inconsistent chunk {} of {} (version {})", chunk.index(), chunk.count(), chunk.version()));
      continue;
    }
    const auto [piece, inserted] = reply.pieces.emplace(chunk.index(), std::move(*chunk.mutable_data()));
    if (!inserted) continue;
    reply.bytes += piece->second.size();
    if (reply.bytes > reply.total_bytes) {
      restart(fmt::format("more than total_bytes {}", reply.total_bytes));
      continue;
    }
    if (static_cast<int32_t>(reply.pieces.size()) < reply.count) continue;

    std::string blob;
    blob.reserve(reply.bytes);
    for (const auto& [index, data] : reply.pieces) blob += data;
    if (blob.size() != reply.total_bytes || Crc32(blob) != reply.crc32) {
      ++corrupt_replies_;
      restart(fmt::format("{} bytes with CRC-32 {:08x}, expected {} bytes with {:08x}", blob.size(), Crc32(blob),
                          reply.total_bytes, reply.crc32));
      continue;
    }
    try {
      VerifyCheckpointBytes(blob, fmt::format("{}: version {}", transport::kParamBlobTopic, reply.version));
    } catch (const Error& e) {
      ++corrupt_replies_;
      restart(e.what());
      continue;
    }
    if (fetched_version != nullptr) *fetched_version = reply.version;
    last_error_.clear();
    return blob;
  }
  last_error_ = fmt::format("version {}: no complete reply within {} s", version, timeout_s);
  return std::nullopt;
}

bool ParamClient::Upload(int64_t version, std::string_view blob, int chunk_bytes) {
  if (chunk_bytes < 1) {
    ThrowError("{}: upload of version {}: chunk_bytes {}: must be >= 1", requester_id_, version, chunk_bytes);
  }
  auto log = GetLogger(kLogger);
  // Samples written before the server's reader matched would be lost.
  const double wait_s = transport::ParamTransferQos().max_blocking_s;
  if (!WaitFor([&] { return upload_writer_->matched_readers() > 0; }, After(wait_s))) {
    last_error_ = fmt::format("upload of version {}: no param_server matched within {} s", version, wait_s);
    log->warn("{}: {}", requester_id_, last_error_);
    return false;
  }
  const size_t piece = static_cast<size_t>(chunk_bytes);
  const int32_t count = static_cast<int32_t>(std::max<size_t>(1, (blob.size() + piece - 1) / piece));
  ParamChunk chunk;
  chunk.set_nonce(NewNonce());
  chunk.set_version(version);
  chunk.set_count(count);
  chunk.set_total_bytes(blob.size());
  chunk.set_crc32(Crc32(blob.data(), blob.size()));
  for (int32_t i = 0; i < count; ++i) {
    const size_t begin = std::min(static_cast<size_t>(i) * piece, blob.size());
    chunk.set_index(i);
    chunk.set_data(std::string(blob.substr(begin, piece)));
    if (!upload_writer_->Write(requester_id_, chunk.SerializeAsString())) {
      last_error_ = fmt::format("upload of version {}: chunk {} of {} not sent (back-pressure)", version, i, count);
      log->warn("{}: {}", requester_id_, last_error_);
      return false;
    }
  }
  last_error_.clear();
  return true;
}

int ParamClient::matched_servers() const { return announce_reader_->matched_writers(); }

}  // namespace heft::cluster
