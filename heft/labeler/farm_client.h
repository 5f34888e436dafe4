// The CLI's side of the labeler coordinator: one request, one reply, over
// the farm's control topics (heft/labeler/farm_topics.h).
#pragma once

#include <memory>
#include <string>

#include "heft/labeler.pb.h"
#include "heft/transport/bus.h"

namespace heft::labeler {

class FarmClient {
 public:
  FarmClient(transport::Bus& bus, std::string requester);
  // Sends `request` and waits up to timeout_s for its reply (request_id
  // and requester are filled in). Throws heft::Error if no coordinator
  // answers in time, or with the coordinator's error text.
  ControlReply Call(ControlRequest request, double timeout_s);

 private:
  std::string requester_;
  uint64_t next_id_;
  std::unique_ptr<transport::Writer> requests_;
  std::unique_ptr<transport::Reader> replies_;
};

// Every (motion, window) task of a library for `window_s` windows, in
// library order (motion_index = library index). Throws heft::Error naming
// the library on a problem.
std::vector<TaskRef> TasksOfLibrary(const std::string& library_dir, double window_s);

// A progress bar line: "job-0001 running [#####.....] 120/240 windows  3.2/s  ETA 37s".
std::string FormatJobStatus(const JobStatus& status);

}  // namespace heft::labeler
