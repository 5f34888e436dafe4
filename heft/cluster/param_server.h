// The param_server's logic over a transport::Bus (services/param_server is
// a thin main around it): takes uploaded checkpoint versions from the
// learner, stores them (ParamStore), announces the latest, and serves any
// stored version to whoever asks.
//
// Topics (heft/transport/topics.h):
//  - kParamUploadTopic in: ParamChunk pieces, assembled per (version,
//    nonce); the whole blob must match total_bytes and crc32 and be a valid
//    checkpoint file with a version newer than the latest stored.
//  - kParamAnnounceTopic out: a ParamAnnouncement of the latest version,
//    after each accepted upload and at start (transient-local, so late
//    joiners get it).
//  - kParamRequestTopic in / kParamBlobTopic out: ParamRequest -> the
//    version's ParamChunk pieces (requester and nonce echoed), or one chunk
//    with `error` set.
//  - kStatusTopic out: a Heartbeat (role PARAM_SERVER) every
//    heartbeat_period_s.
// A bad message or upload is rejected, logged and counted; the server keeps
// serving.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <exception>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "heft/cluster.pb.h"
#include "heft/cluster/param_store.h"
#include "heft/cluster/service_identity.h"
#include "heft/train.pb.h"
#include "heft/transport/bus.h"

namespace heft::cluster {

// Throws heft::Error "SOURCE: field param_server.FIELD: VALUE: must be ..."
// on the first out-of-range field.
void ValidateParamServerConfig(const ParamServerConfig& config, const std::string& source);

struct ParamServerStats {
  int64_t uploads_accepted = 0;
  // Every upload that was not stored: bad size or CRC-32, not a checkpoint,
  // version regression, inconsistent or oversized chunks, timed out, evicted.
  int64_t uploads_rejected = 0;
  int64_t uploads_timed_out = 0;  // the part of uploads_rejected that timed out
  int64_t requests_served = 0;
  int64_t requests_failed = 0;    // answered with an error chunk
  // Dropped while queued: the same requester asked again before it was served
  // (it reads only the reply to its newest request).
  int64_t requests_superseded = 0;
  int64_t replies_abandoned = 0;  // back-pressure outlasted the blob writer mid-reply
  int64_t bad_messages = 0;       // payloads that are not the topic's message
  int64_t uploads_pending = 0;    // uploads being assembled now (as of the last Poll)
  std::string last_rejection;     // why the last upload was rejected
};

class ParamServer {
 public:
  // Validates `config` (throws heft::Error naming the field), opens the
  // store in `store_dir` (throws heft::Error naming it), creates the topics
  // and announces the latest stored version, so a restarted server carries
  // on where it stopped. Throws heft::Error on a middleware failure.
  ParamServer(transport::Bus& bus, const ParamServerConfig& config, const std::string& store_dir,
              const std::string& id);
  ~ParamServer();

  ParamServer(const ParamServer&) = delete;
  ParamServer& operator=(const ParamServer&) = delete;

  // One step: waits up to timeout_s for the first message, handles what has
  // arrived (uploads and requests, interleaved, at most a bounded number),
  // drops uploads idle past upload_timeout_s and heartbeats when due.
  // Returns the messages handled. Bad input never throws; a middleware
  // failure does (the receive thread's too: Poll rethrows it). Poll and Run
  // belong to one thread at a time.
  //
  // The topics are read by the server's own receive thread (started here,
  // stopped by the destructor), which never writes: it moves uploads and
  // requests into memory queues that Poll handles, each stamped with its
  // arrival. A reply held up by a requester that does not read
  // (back-pressure, up to the blob writer's max_blocking_s) therefore does
  // not leave the learner's uploads undrained: up to max_upload_bytes of
  // upload chunks wait in memory meanwhile (past that, the learner meets
  // back-pressure again). Idle uploads expire by arrival times, so a chunk
  // that waited in the queue does not make its upload look idle.
  int Poll(double timeout_s);
  // Polls until `stop` is set (checked at least every 0.1 s between messages).
  void Run(const std::atomic<bool>& stop);

  // Thread-safe.
  ParamServerStats stats() const;
  int64_t latest_version() const { return store_.Latest(); }
  const ParamStore& store() const { return store_; }
  const std::string& id() const { return identity_.id(); }

 private:
  using Clock = std::chrono::steady_clock;
  using UploadKey = std::pair<int64_t, uint64_t>;  // (version, nonce)

  struct PendingUpload {
    int32_t count = 0;
    uint64_t total_bytes = 0;
    uint32_t crc32 = 0;
    std::map<int32_t, std::string> pieces;  // by index
    uint64_t bytes = 0;
    int32_t chunks_seen = 0;
    // Rejected already: the rest of its chunks are dropped quietly (no data kept).
    bool rejected = false;
    Clock::time_point last_chunk;
  };

  // The receive thread: Take from both readers into the queues.
  void ReceiveLoop();
  struct Queued {
    transport::Sample sample;
    std::chrono::steady_clock::time_point arrived;
  };
  // Waits up to timeout_s for a queued message; pops every queued upload
  // chunk (up to `max_uploads`) and one request. False if none came in time.
  // Rethrows a failure of the receive thread.
  bool NextQueued(double timeout_s, int max_uploads, std::vector<Queued>* uploads, std::optional<Queued>* request);
  void HandleUploadChunk(const transport::Sample& sample, std::chrono::steady_clock::time_point arrived);
  void CompleteUpload(const UploadKey& key, PendingUpload* upload);
  void RejectUpload(const UploadKey& key, PendingUpload* upload, const std::string& reason);
  // Forgets the oldest rejected upload once a fixed number (64) are remembered.
  void ForgetOldestRejected();
  // Drops uploads with no chunk arrived in the upload_timeout_s before `now`.
  void ExpireUploads(std::chrono::steady_clock::time_point now);
  void HandleRequest(const transport::Sample& sample);
  void SendError(const ParamRequest& request, const std::string& error);
  void Announce(int64_t version, uint64_t size_bytes, uint32_t crc32, const config::CheckpointManifest& manifest);
  // Announces the newest stored version that still verifies (none if the store is empty).
  void AnnounceLatest();
  void MaybeHeartbeat();

  ParamServerConfig config_;
  ServiceIdentity identity_;
  ParamStore store_;
  std::unique_ptr<transport::Reader> upload_reader_;
  std::unique_ptr<transport::Reader> request_reader_;
  std::unique_ptr<transport::Writer> announce_writer_;
  std::unique_ptr<transport::Writer> blob_writer_;
  std::unique_ptr<transport::Writer> status_writer_;

  std::map<UploadKey, PendingUpload> uploads_;
  int64_t announced_version_ = 0;
  Clock::time_point next_heartbeat_;

  // Filled by receiver_, drained by Poll; guarded by queue_mu_.
  std::mutex queue_mu_;
  std::condition_variable queue_cv_;
  std::deque<Queued> upload_queue_, request_queue_;
  uint64_t upload_queue_bytes_ = 0;
  bool stop_receiving_ = false;
  std::exception_ptr receive_error_;  // the receive thread's failure, for Poll to rethrow
  std::thread receiver_;

  mutable std::mutex stats_mu_;
  ParamServerStats stats_;  // guarded by stats_mu_ (written by the polling thread, read by anyone)
};

}  // namespace heft::cluster
