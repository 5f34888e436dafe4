// The other services' side of the param_server (heft/cluster/param_server.h):
// the learner uploads each new version, workers watch the announcements and
// fetch the versions they act with.
#pragma once

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "heft/cluster.pb.h"
#include "heft/common/rng.h"
#include "heft/transport/bus.h"

namespace heft::cluster {

// One thread at a time (it owns its readers and writers; make one per thread).
class ParamClient {
 public:
  // `requester_id` names this client in requests; the server keys its
  // replies by it. Throws heft::Error on a middleware failure.
  ParamClient(transport::Bus& bus, std::string requester_id);
  ~ParamClient();

  ParamClient(const ParamClient&) = delete;
  ParamClient& operator=(const ParamClient&) = delete;

  // The newest announcement received so far, taking every one that has
  // arrived. Waits up to wait_s only while none has ever arrived. Returns
  // nullopt if none has.
  std::optional<ParamAnnouncement> Latest(double wait_s);

  // Fetches `version` (0: the latest stored): sends a ParamRequest with a
  // fresh nonce, assembles the reply chunks for that nonce and verifies
  // their CRC-32 and the checkpoint bytes. Asks again (with a new nonce)
  // when no chunk arrives for request_retry_s or the reply is bad. Returns
  // the checkpoint file's bytes; `fetched_version` (when given) receives
  // its version. Returns nullopt, with last_error() saying why, if the
  // server answers that it cannot serve the version or timeout_s passes.
  std::optional<std::string> Fetch(int64_t version, double timeout_s, int64_t* fetched_version = nullptr);

  // Writes `blob` as `version` in ParamChunk pieces of chunk_bytes. Returns
  // false (logged) if no param_server is matched, or back-pressure outlasts
  // the topic's blocking limit (ParamTransferQos) on a chunk. True means
  // every chunk was written, not that the server stored it: its
  // announcement says so. Throws heft::Error if chunk_bytes < 1.
  bool Upload(int64_t version, std::string_view blob, int chunk_bytes);

  const std::string& requester_id() const { return requester_id_; }
  // Why the last Fetch or Upload failed.
  const std::string& last_error() const { return last_error_; }
  // Complete replies whose bytes failed their CRC-32 or the checkpoint
  // check (Fetch asked again): a server that served a corrupt checkpoint.
  int64_t corrupt_replies() const { return corrupt_replies_; }
  // param_server announcement writers currently matched (0: none discovered).
  int matched_servers() const;
  // How long Fetch waits for a reply chunk before asking again (default 1 s).
  void set_request_retry_s(double seconds) { request_retry_s_ = seconds; }

 private:
  uint64_t NewNonce();

  transport::Bus& bus_;
  std::string requester_id_;
  std::unique_ptr<transport::Reader> announce_reader_;
  std::unique_ptr<transport::Writer> request_writer_;
  std::unique_ptr<transport::Writer> upload_writer_;
  std::optional<ParamAnnouncement> latest_;
  std::string last_error_;
  int64_t corrupt_replies_ = 0;
  double request_retry_s_ = 1.0;
  Rng nonce_rng_;
};

}  // namespace heft::cluster
