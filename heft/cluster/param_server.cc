#include "heft/cluster/param_server.h"

#include <algorithm>
#include <thread>
#include <vector>

#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/rl/checkpoint.h"
#include "heft/transport/topics.h"

namespace heft::cluster {
namespace {

constexpr const char* kLogger = "param_server";
// The announcement's instance key: one instance, so keep-last-1 holds the latest only.
constexpr const char* kAnnounceKey = "latest";
// Messages one Poll handles at most, so a burst cannot hold off timeouts and heartbeats.
constexpr int kMaxMessagesPerPoll = 256;
// The receive thread waits on each topic in turn for slices this long.
constexpr double kWaitSliceS = 0.005;
constexpr double kRunPollS = 0.1;
// Requests the receive thread queues at most (each is a few bytes; past this the thread waits).
constexpr size_t kMaxQueuedRequests = 1024;
// Rejected uploads remembered (to drop the rest of their chunks quietly); older ones are forgotten.
constexpr int kMaxRejectedRemembered = 64;

std::chrono::steady_clock::duration Seconds(double s) {
  return std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(s));
}

std::string Describe(const std::vector<int64_t>& versions) {
  std::string s;
  for (int64_t v : versions) s += (s.empty() ? "" : ",") + std::to_string(v);
  return "[" + s + "]";
}

// Validates before the members that rely on the config are built.
const ParamServerConfig& Validated(const ParamServerConfig& config, const std::string& source) {
  ValidateParamServerConfig(config, source);
  return config;
}

}  // namespace

void ValidateParamServerConfig(const ParamServerConfig& c, const std::string& source) {
  auto fail = [&](const char* field, auto value, const char* expected) {
    ThrowError("{}: field param_server.{}: {}: must be {}", source, field, value, expected);
  };
  if (c.keep_versions() < 1) fail("keep_versions", c.keep_versions(), ">= 1");
  if (c.chunk_bytes() < 1) fail("chunk_bytes", c.chunk_bytes(), ">= 1");
  if (!(c.heartbeat_period_s() > 0)) fail("heartbeat_period_s", c.heartbeat_period_s(), "> 0");
  if (!(c.upload_timeout_s() > 0)) fail("upload_timeout_s", c.upload_timeout_s(), "> 0");
  if (c.max_pending_uploads() < 1) fail("max_pending_uploads", c.max_pending_uploads(), ">= 1");
  if (c.max_upload_bytes() < 1) fail("max_upload_bytes", c.max_upload_bytes(), ">= 1");
}

ParamServer::ParamServer(transport::Bus& bus, const ParamServerConfig& config, const std::string& store_dir,
                         const std::string& id)
    : config_(Validated(config, id)),
      identity_(id, Heartbeat::PARAM_SERVER),
      store_(store_dir, config.keep_versions()) {
  upload_reader_ = bus.CreateReader(transport::kParamUploadTopic, transport::ParamTransferQos());
  request_reader_ = bus.CreateReader(transport::kParamRequestTopic, transport::ParamTransferQos());
  announce_writer_ = bus.CreateWriter(transport::kParamAnnounceTopic, transport::ParamAnnounceQos());
  blob_writer_ = bus.CreateWriter(transport::kParamBlobTopic, transport::ParamTransferQos());
  status_writer_ = bus.CreateWriter(transport::kStatusTopic, transport::StatusQos());
  GetLogger(kLogger)->info("{}: store {} holds versions {} (keep {}); bus {}", id, store_.dir(),
                           Describe(store_.Versions()), config_.keep_versions(), bus.Describe());
  AnnounceLatest();
  next_heartbeat_ = Clock::now();
  MaybeHeartbeat();
  receiver_ = std::thread([this] { ReceiveLoop(); });
}

ParamServer::~ParamServer() {
  {
    std::lock_guard<std::mutex> lock(queue_mu_);
    stop_receiving_ = true;
  }
  queue_cv_.notify_all();
  receiver_.join();
}

ParamServerStats ParamServer::stats() const {
  std::lock_guard<std::mutex> lock(stats_mu_);
  return stats_;
}

void ParamServer::ReceiveLoop() {
  // Room for one whole upload of the largest size accepted (and at least one chunk).
  const uint64_t max_queued_bytes = std::max<uint64_t>(config_.max_upload_bytes(), config_.chunk_bytes());
  // Queues one sample, waiting while its queue is full (back-pressure then reaches the writer).
  auto push = [&](bool is_upload, transport::Sample&& sample) {
    const auto arrived = Clock::now();
    std::unique_lock<std::mutex> lock(queue_mu_);
    const uint64_t bytes = sample.payload.size();
    queue_cv_.wait(lock, [&] {
      return stop_receiving_ || (is_upload ? upload_queue_.empty() || upload_queue_bytes_ + bytes <= max_queued_bytes
                                           : request_queue_.size() < kMaxQueuedRequests);
    });
    if (stop_receiving_) return false;
    if (is_upload) {
      upload_queue_bytes_ += bytes;
      upload_queue_.push_back({std::move(sample), arrived});
    } else {
      // A requester only reads the reply to its newest request (ParamClient matches the nonce):
      // a newer one from the same requester takes the queued one's place. (Requesters write their
      // requests keyed by their own id, as ParamClient does; the key is what is compared.)
      auto same = std::find_if(request_queue_.begin(), request_queue_.end(),
                               [&](const Queued& q) { return q.sample.key == sample.key; });
      if (same != request_queue_.end()) {
        same->sample = std::move(sample);
        same->arrived = arrived;
        std::lock_guard<std::mutex> stats_lock(stats_mu_);
        ++stats_.requests_superseded;
      } else {
        request_queue_.push_back({std::move(sample), arrived});
      }
    }
    queue_cv_.notify_all();
    return true;
  };
  try {
    transport::Sample sample;
    while (true) {
      {
        std::lock_guard<std::mutex> lock(queue_mu_);
        if (stop_receiving_) return;
      }
      bool took = false;
      if (upload_reader_->Take(&sample, 0)) {
        if (!push(/*is_upload=*/true, std::move(sample))) return;
        took = true;
      }
      if (request_reader_->Take(&sample, 0)) {
        if (!push(/*is_upload=*/false, std::move(sample))) return;
        took = true;
      }
      if (!took && upload_reader_->Take(&sample, kWaitSliceS)) {
        if (!push(/*is_upload=*/true, std::move(sample))) return;
      }
    }
  } catch (...) {
    // A middleware failure: Poll rethrows it (the service then exits and is restarted).
    std::lock_guard<std::mutex> lock(queue_mu_);
    receive_error_ = std::current_exception();
    queue_cv_.notify_all();
  }
}

bool ParamServer::NextQueued(double timeout_s, int max_uploads, std::vector<Queued>* uploads,
                             std::optional<Queued>* request) {
  std::unique_lock<std::mutex> lock(queue_mu_);
  const bool any = queue_cv_.wait_for(lock, std::chrono::duration<double>(std::max(0.0, timeout_s)), [&] {
    return !upload_queue_.empty() || !request_queue_.empty() || receive_error_ != nullptr;
  });
  if (receive_error_ != nullptr) std::rethrow_exception(receive_error_);
  if (!any) return false;
  while (!upload_queue_.empty() && static_cast<int>(uploads->size()) < max_uploads) {
    upload_queue_bytes_ -= upload_queue_.front().sample.payload.size();
    uploads->push_back(std::move(upload_queue_.front()));
    upload_queue_.pop_front();
  }
  if (!request_queue_.empty() && static_cast<int>(uploads->size()) < max_uploads) {
    *request = std::move(request_queue_.front());
    request_queue_.pop_front();
  }
  queue_cv_.notify_all();
  return true;
}

int ParamServer::Poll(double timeout_s) {
  const auto deadline = Clock::now() + Seconds(std::max(0.0, timeout_s));
  int handled = 0;
  while (handled < kMaxMessagesPerPoll) {
    // Every queued upload chunk, then one request: uploads never wait behind a queue of requests
    // (each reply may be held up to max_blocking_s), and requests are still served in turn.
    const double left_s = handled > 0 ? 0.0 : std::chrono::duration<double>(deadline - Clock::now()).count();
    std::vector<Queued> uploads;
    std::optional<Queued> request;
    if (!NextQueued(left_s, kMaxMessagesPerPoll - handled, &uploads, &request)) break;
    for (const Queued& u : uploads) {
      HandleUploadChunk(u.sample, u.arrived);
      ++handled;
    }
    if (request) {
      HandleRequest(request->sample);
      ++handled;
    }
  }
  // Everything that arrived before the oldest queued chunk has been handled: an upload idle
  // past the timeout before then is idle, whatever waits in the queue.
  Clock::time_point seen_until = Clock::now();
  {
    std::lock_guard<std::mutex> lock(queue_mu_);
    if (!upload_queue_.empty()) seen_until = upload_queue_.front().arrived;
  }
  ExpireUploads(seen_until);
  {
    std::lock_guard<std::mutex> lock(stats_mu_);
    stats_.uploads_pending =
        std::count_if(uploads_.begin(), uploads_.end(), [](const auto& u) { return !u.second.rejected; });
  }
  MaybeHeartbeat();
  return handled;
}

void ParamServer::Run(const std::atomic<bool>& stop) {
  while (!stop.load()) Poll(kRunPollS);
}

void ParamServer::HandleUploadChunk(const transport::Sample& sample, Clock::time_point arrived) {
  ParamChunk chunk;
  if (!chunk.ParseFromString(sample.payload)) {
    std::lock_guard<std::mutex> lock(stats_mu_);
    ++stats_.bad_messages;
    GetLogger(kLogger)->warn("{}: {}: dropped a payload that is not a ParamChunk ({} bytes)", id(),
                             transport::kParamUploadTopic, sample.payload.size());
    return;
  }
  const UploadKey key{chunk.version(), chunk.nonce()};
  const auto now = arrived;
  auto it = uploads_.find(key);
  if (it != uploads_.end() && it->second.rejected) {
    // The rest of an upload already refused: drop quietly; forget it once all its chunks passed.
    it->second.last_chunk = now;
    if (++it->second.chunks_seen >= it->second.count) uploads_.erase(it);
    return;
  }
  // Checks of the chunk alone (a fresh entry is made to carry the rejection).
  std::string reason;
  if (chunk.version() < 1) {
    reason = fmt::format("version {}: must be >= 1", chunk.version());
  } else if (chunk.count() < 1 || chunk.index() < 0 || chunk.index() >= chunk.count()) {
    reason = fmt::format("chunk index {} of count {}: out of range", chunk.index(), chunk.count());
  } else if (chunk.total_bytes() > config_.max_upload_bytes()) {
    reason = fmt::format("total_bytes {} exceeds max_upload_bytes {}", chunk.total_bytes(), config_.max_upload_bytes());
  } else if (static_cast<uint64_t>(chunk.count()) > std::max<uint64_t>(chunk.total_bytes(), 1)) {
    reason = fmt::format("{} chunks for {} bytes", chunk.count(), chunk.total_bytes());
  }
  if (it == uploads_.end()) {
    if (reason.empty() && chunk.version() <= store_.Latest()) {
      reason = fmt::format("version {} is not newer than the latest stored version {}", chunk.version(),
                           store_.Latest());
    }
    // Bounded memory: make room by dropping the upload that has waited longest for its next chunk.
    if (reason.empty()) {
      int live = 0;
      auto oldest = uploads_.end();
      for (auto u = uploads_.begin(); u != uploads_.end(); ++u) {
        if (u->second.rejected) continue;
        ++live;
        if (oldest == uploads_.end() || u->second.last_chunk < oldest->second.last_chunk) oldest = u;
      }
      if (live >= config_.max_pending_uploads() && oldest != uploads_.end()) {
        RejectUpload(oldest->first, &oldest->second,
                     fmt::format("evicted: {} uploads pending (max_pending_uploads)", live));
      }
    }
    ForgetOldestRejected();
    it = uploads_.emplace(key, PendingUpload{}).first;
    it->second.count = std::max(chunk.count(), 1);
    it->second.total_bytes = chunk.total_bytes();
    it->second.crc32 = chunk.crc32();
  }
  PendingUpload& upload = it->second;
  upload.last_chunk = now;
  ++upload.chunks_seen;
  if (reason.empty() && (chunk.count() != upload.count || chunk.total_bytes() != upload.total_bytes ||
                         chunk.crc32() != upload.crc32)) {
    reason = fmt::format("chunk {} says count {}, total_bytes {}, crc32 {:08x}; the first said {}, {}, {:08x}",
                         chunk.index(), chunk.count(), chunk.total_bytes(), chunk.crc32(), upload.count,
                         upload.total_bytes, upload.crc32);
  }
  // A repeated index is a duplicate delivery: the first copy stands.
  if (reason.empty() && upload.pieces.count(chunk.index()) > 0) return;
  if (reason.empty() && upload.bytes + chunk.data().size() > upload.total_bytes) {
    reason = fmt::format("chunks hold more than total_bytes {}", upload.total_bytes);
  }
  if (!reason.empty()) {
    RejectUpload(key, &upload, reason);
    if (upload.chunks_seen >= upload.count) uploads_.erase(key);
    return;
  }
  upload.bytes += chunk.data().size();
  upload.pieces.emplace(chunk.index(), std::move(*chunk.mutable_data()));
  if (static_cast<int32_t>(upload.pieces.size()) == upload.count) {
    CompleteUpload(key, &upload);
    uploads_.erase(key);
  }
}

void ParamServer::CompleteUpload(const UploadKey& key, PendingUpload* upload) {
  std::string blob;
  blob.reserve(upload->bytes);
  for (auto& [index, piece] : upload->pieces) blob += piece;
  upload->pieces.clear();
  if (blob.size() != upload->total_bytes) {
    return RejectUpload(key, upload, fmt::format("{} bytes, total_bytes says {}", blob.size(), upload->total_bytes));
  }
  const uint32_t crc = Crc32(blob);
  if (crc != upload->crc32) {
    return RejectUpload(key, upload, fmt::format("CRC-32 {:08x}, the chunks say {:08x}", crc, upload->crc32));
  }
  config::CheckpointManifest manifest;
  try {
    manifest = ParseCheckpointManifest(blob, fmt::format("upload of version {}", key.first));
    store_.Put(key.first, blob);
  } catch (const Error& e) {
    return RejectUpload(key, upload, e.what());
  }
  {
    std::lock_guard<std::mutex> lock(stats_mu_);
    ++stats_.uploads_accepted;
  }
  GetLogger(kLogger)->info("{}: stored version {} ({} bytes, {} iteration {}); versions {}", id(), key.first,
                           blob.size(), config::TrainConfig::Phase_Name(manifest.phase()), manifest.iteration(),
                           Describe(store_.Versions()));
  Announce(key.first, blob.size(), crc, manifest);
}

void ParamServer::RejectUpload(const UploadKey& key, PendingUpload* upload, const std::string& reason) {
  upload->rejected = true;
  upload->pieces.clear();
  {
    std::lock_guard<std::mutex> lock(stats_mu_);
    ++stats_.uploads_rejected;
    stats_.last_rejection = reason;
  }
  GetLogger(kLogger)->warn("{}: rejected the upload of version {} (nonce {:016x}): {}", id(), key.first, key.second,
                           reason);
}

void ParamServer::ForgetOldestRejected() {
  // Rejected uploads hold no data, but a flood of bad first chunks must not grow the map without bound.
  std::vector<std::map<UploadKey, PendingUpload>::iterator> rejected;
  for (auto it = uploads_.begin(); it != uploads_.end(); ++it) {
    if (it->second.rejected) rejected.push_back(it);
  }
  if (static_cast<int>(rejected.size()) < kMaxRejectedRemembered) return;
  const auto oldest = std::min_element(rejected.begin(), rejected.end(),
                                       [](auto a, auto b) { return a->second.last_chunk < b->second.last_chunk; });
  uploads_.erase(*oldest);
}

void ParamServer::ExpireUploads(Clock::time_point now) {
  const auto timeout = Seconds(config_.upload_timeout_s());
  for (auto it = uploads_.begin(); it != uploads_.end();) {
    PendingUpload& u = it->second;
    if (now - u.last_chunk < timeout) {
      ++it;
      continue;
    }
    if (!u.rejected) {
      {
        std::lock_guard<std::mutex> lock(stats_mu_);
        ++stats_.uploads_timed_out;
      }
      RejectUpload(it->first, &u,
                   fmt::format("timed out with {} of {} chunks after {} s without one", u.pieces.size(), u.count,
                               config_.upload_timeout_s()));
    }
    it = uploads_.erase(it);
  }
}

void ParamServer::HandleRequest(const transport::Sample& sample) {
  ParamRequest request;
  if (!request.ParseFromString(sample.payload)) {
    std::lock_guard<std::mutex> lock(stats_mu_);
    ++stats_.bad_messages;
    GetLogger(kLogger)->warn("{}: {}: dropped a payload that is not a ParamRequest ({} bytes)", id(),
                             transport::kParamRequestTopic, sample.payload.size());
    return;
  }
  if (request.version() < 0) return SendError(request, fmt::format("version {}: must be >= 0", request.version()));
  const int64_t version = request.version() == 0 ? store_.Latest() : request.version();
  if (version == 0) return SendError(request, "no version stored yet");
  std::string error;
  const std::optional<std::string> blob = store_.Get(version, &error);
  if (!blob) {
    SendError(request, error);
    // It was corrupt on disk and is now forgotten: announce what is left.
    if (version == announced_version_) AnnounceLatest();
    return;
  }
  const uint32_t crc = Crc32(*blob);
  const size_t chunk_bytes = static_cast<size_t>(config_.chunk_bytes());
  const int32_t count = static_cast<int32_t>(std::max<size_t>(1, (blob->size() + chunk_bytes - 1) / chunk_bytes));
  ParamChunk chunk;
  chunk.set_requester(request.requester());
  chunk.set_nonce(request.nonce());
  chunk.set_version(version);
  chunk.set_count(count);
  chunk.set_total_bytes(blob->size());
  chunk.set_crc32(crc);
  for (int32_t i = 0; i < count; ++i) {
    const size_t begin = static_cast<size_t>(i) * chunk_bytes;
    chunk.set_index(i);
    chunk.set_data(blob->substr(begin, std::min(chunk_bytes, blob->size() - std::min(begin, blob->size()))));
    if (!blob_writer_->Write(request.requester(), chunk.SerializeAsString())) {
      // The requester is not reading: it retries with a fresh nonce if it still wants the version.
      std::lock_guard<std::mutex> lock(stats_mu_);
      ++stats_.replies_abandoned;
      GetLogger(kLogger)->warn("{}: abandoned the reply of version {} to {} at chunk {} of {} (back-pressure)", id(),
                               version, request.requester(), i, count);
      return;
    }
  }
  std::lock_guard<std::mutex> lock(stats_mu_);
  ++stats_.requests_served;
}

void ParamServer::SendError(const ParamRequest& request, const std::string& error) {
  {
    std::lock_guard<std::mutex> lock(stats_mu_);
    ++stats_.requests_failed;
  }
  GetLogger(kLogger)->warn("{}: request of version {} from {}: {}", id(), request.version(), request.requester(),
                           error);
  ParamChunk chunk;
  chunk.set_requester(request.requester());
  chunk.set_nonce(request.nonce());
  chunk.set_version(request.version());
  chunk.set_index(0);
  chunk.set_count(1);
  chunk.set_error(error);
  if (!blob_writer_->Write(request.requester(), chunk.SerializeAsString())) {
    GetLogger(kLogger)->warn("{}: could not send the error reply to {} (back-pressure)", id(), request.requester());
  }
}

void ParamServer::Announce(int64_t version, uint64_t size_bytes, uint32_t crc32,
                           const config::CheckpointManifest& manifest) {
  ParamAnnouncement a;
  a.set_version(version);
  a.set_size_bytes(size_bytes);
  a.set_crc32(crc32);
  a.set_phase(manifest.phase());
  a.set_iteration(manifest.iteration());
  a.set_frames(manifest.frames());
  a.set_robot(manifest.robot());
  a.set_wall_time(WallTime());
  for (int64_t v : store_.Versions()) a.add_stored_versions(v);
  // Keep-last-1: a write never waits, and the sample is held for late joiners.
  if (!announce_writer_->Write(kAnnounceKey, a.SerializeAsString())) {
    GetLogger(kLogger)->error("{}: could not announce version {}", id(), version);
    return;
  }
  announced_version_ = version;
}

void ParamServer::AnnounceLatest() {
  std::vector<int64_t> versions = store_.Versions();
  for (auto it = versions.rbegin(); it != versions.rend(); ++it) {
    // Get verifies the file again; a corrupt one is moved aside and the next older one is tried.
    const std::optional<std::string> blob = store_.Get(*it);
    if (!blob) continue;
    try {
      Announce(*it, blob->size(), Crc32(*blob), ParseCheckpointManifest(*blob, store_.PathFor(*it)));
      GetLogger(kLogger)->info("{}: announced version {}", id(), *it);
      return;
    } catch (const Error& e) {
      GetLogger(kLogger)->error("{}: version {} not announced: {}", id(), *it, e.what());
    }
  }
  announced_version_ = 0;
}

void ParamServer::MaybeHeartbeat() {
  const auto now = Clock::now();
  if (now < next_heartbeat_) return;
  next_heartbeat_ = now + Seconds(config_.heartbeat_period_s());
  const ParamServerStats s = stats();
  Heartbeat beat = identity_.NewHeartbeat("serving");
  beat.set_version(store_.Latest());
  beat.set_message(fmt::format(
      "stored={} uploads_accepted={} uploads_rejected={} uploads_timed_out={} uploads_pending={} "
      "requests_served={} requests_failed={} requests_superseded={} replies_abandoned={} bad_messages={} "
      "corrupt_files={}",
      Describe(store_.Versions()), s.uploads_accepted, s.uploads_rejected, s.uploads_timed_out, s.uploads_pending,
      s.requests_served, s.requests_failed, s.requests_superseded, s.replies_abandoned, s.bad_messages,
      store_.corrupt_files()));
  if (!status_writer_->Write(identity_.id(), beat.SerializeAsString())) {
    GetLogger(kLogger)->warn("{}: heartbeat not sent", id());
  }
}

}  // namespace heft::cluster
