// The CLI's side of the labeler farm: one request, one reply, over the
// farm's control topics (heft/labeler/farm_topics.h); the checks a job gets
// before it is sent; the cap trace plot of a finished job.
#pragma once

#include <memory>
#include <string>

#include "heft/env.pb.h"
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
  // Whether the last Call threw because no reply came in time (else it
  // threw the coordinator's error, or returned).
  bool last_call_timed_out() const { return timed_out_; }

 private:
  std::string requester_;
  uint64_t next_id_;
  bool timed_out_ = false;
  std::unique_ptr<transport::Writer> requests_;
  std::unique_ptr<transport::Reader> replies_;
};

// Every (motion, window) task of a library for `window_s` windows, in
// library order (motion_index = library index). Throws heft::Error naming
// the library on a problem.
std::vector<TaskRef> TasksOfLibrary(const std::string& library_dir, double window_s);

// A SUBMIT's idempotency key (ControlRequest.submit_key): 32 random hex
// digits.
// (CheckSubmitKey, coordinator.h, checks a caller's own.)
std::string NewSubmitKey();

// What `labeler submit` asks for, checked before anything is sent: the
// library exists and is for `robot` at the expert env's control rate, the
// expert loads for that robot (its CRC recorded), the grid, window and ramp
// are valid (ParseLoadGrid, ValidateSearchSettings). Paths become absolute:
// every role must see them at the same place. Throws heft::Error naming the
// option and value.
LabelJobSpec CheckedJobSpec(const std::string& motions, const std::string& expert, const std::string& robot,
                            double window_s, const std::string& grid, double ramp_s, const std::string& method);

// The settings of a trace plot: the loads come from the training env (the
// expert's own env, or `training_env` when given) at WPC progress p.
struct TracePlotOptions {
  std::string training_env;  // an EnvConfig text proto; empty: the expert's env
  double progress = 1.0;
};

// Writes `out` (.svg): motion `motion`'s caps in `caps` (a finished job's
// caps file, made with `spec`) with the loads a training env samples under
// them. Throws heft::Error naming the option and value.
void WriteJobTracePlot(const LabelJobSpec& spec, const config::PayloadCapsFile& caps, const std::string& motion,
                       const std::string& out, const TracePlotOptions& options, size_t* samples = nullptr);

// A progress bar line: "job-0001 running [#####.....] 120/240 windows  3.2/s  ETA 37s".
std::string FormatJobStatus(const JobStatus& status);

}  // namespace heft::labeler
