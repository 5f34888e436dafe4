#include "heft/labeler/farm_client.h"

#include <algorithm>
#include <chrono>
#include <random>
#include <thread>

#include "fmt/format.h"
#include "heft/common/error.h"
#include "heft/labeler/farm_topics.h"
#include "heft/motion/motion_library.h"
#include "heft/wpc/window_search.h"

namespace heft::labeler {

FarmClient::FarmClient(transport::Bus& bus, std::string requester) : requester_(std::move(requester)) {
  std::random_device rd;
  next_id_ = (static_cast<uint64_t>(rd()) << 32) | rd();
  requests_ = bus.CreateWriter(kControlTopic, FarmQos());
  replies_ = bus.CreateReader(kControlReplyTopic, FarmQos());
}

ControlReply FarmClient::Call(ControlRequest request, double timeout_s) {
  request.set_requester(requester_);
  request.set_request_id(++next_id_);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  // Discovery is asynchronous: wait for the coordinator's reader first.
  while (requests_->matched_readers() == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      ThrowError("no labeler coordinator answered within {} s (is `labeler coordinator` running on this DDS domain?)",
                 timeout_s);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // let its reply writer match our reader too
  if (!requests_->Write(requester_, request.SerializeAsString())) ThrowError("the coordinator is not taking requests");
  transport::Sample s;
  while (std::chrono::steady_clock::now() < deadline) {
    if (!replies_->Take(&s, 0.05)) continue;
    ControlReply reply;
    if (!reply.ParseFromString(s.payload) || reply.requester() != requester_ || reply.request_id() != request.request_id()) {
      continue;
    }
    if (!reply.error().empty()) ThrowError("{}", reply.error());
    return reply;
  }
  ThrowError("the labeler coordinator did not reply within {} s", timeout_s);
}

std::vector<TaskRef> TasksOfLibrary(const std::string& library_dir, double window_s) {
  auto lib = MotionLibrary::Open(library_dir);
  std::vector<TaskRef> tasks;
  for (size_t i = 0; i < lib->size(); ++i) {
    const auto& e = lib->entry(i);
    // As the labeler counts them: NumWindows of the clip's duration, (n - 1) / fps.
    const int windows = NumWindows(std::max(0, e.num_frames - 1) / lib->fps(), window_s);
    for (int w = 0; w < windows; ++w) {
      TaskRef t;
      t.set_task_index(static_cast<int>(tasks.size()));
      t.set_motion_index(static_cast<int>(i));
      t.set_motion_name(e.name);
      t.set_window(w);
      tasks.push_back(t);
    }
  }
  if (tasks.empty()) ThrowError("{}: the library has no windows to label", library_dir);
  return tasks;
}

std::string FormatJobStatus(const JobStatus& s) {
  constexpr int kWidth = 30;
  const int filled = s.total() > 0 ? static_cast<int>(kWidth * static_cast<double>(s.done()) / s.total()) : 0;
  std::string bar(filled, '#');
  bar += std::string(kWidth - filled, '.');
  std::string eta = "-";
  if (s.state() == "done") {
    eta = "done";
  } else if (s.windows_per_second() > 0) {
    eta = fmt::format("{:.0f}s", (s.total() - s.done()) / s.windows_per_second());
  }
  return fmt::format("{} {:<9} [{}] {}/{} windows  {:.2f}/s  ETA {}  (leased {}, duplicates {}, rollouts {})", s.job_id(),
                     s.state(), bar, s.done(), s.total(), s.windows_per_second(), eta, s.leased(), s.duplicates(),
                     s.rollouts());
}

}  // namespace heft::labeler
