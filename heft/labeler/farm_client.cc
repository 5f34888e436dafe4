#include "heft/labeler/farm_client.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <random>
#include <thread>

#include "fmt/format.h"
#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/labeler/farm_worker.h"
#include "heft/rl/checkpoint.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/env_config.h"
#include "heft/sim/payload.h"
#include "heft/wpc/expert.h"
#include "heft/wpc/trace_plot.h"
#include "heft/labeler/farm_topics.h"
#include "heft/motion/motion_library.h"
#include "heft/wpc/window_search.h"

namespace heft::labeler {
namespace {

namespace fs = std::filesystem;

std::string RobotSpecPath(const std::string& robot) {
  if (robot != "g1" && robot != "l7") ThrowError("--robot: '{}': expected g1 or l7", robot);
  return SourcePath("configs/robots/" + robot + ".textproto");
}

}  // namespace

LabelJobSpec CheckedJobSpec(const std::string& motions, const std::string& expert, const std::string& robot,
                            double window, const std::string& grid, double ramp, const std::string& method) {
  LabelJobSpec spec;
  if (!fs::is_directory(motions)) ThrowError("--motions: '{}': no such motion library", motions);
  spec.set_motions(fs::absolute(motions).string());
  spec.set_robot(robot);
  spec.set_robot_spec(RobotSpecPath(robot));
  auto lib = MotionLibrary::Open(spec.motions());
  if (lib->robot() != robot) ThrowError("--motions: {}: library is for robot '{}', --robot is '{}'", motions, lib->robot(), robot);
  auto model = RobotModel::Load(spec.robot_spec());
  if (BuiltinExpert(expert)) {
    spec.set_expert(expert);
  } else {
    if (!fs::exists(expert)) ThrowError("--expert: '{}': no such checkpoint", expert);
    spec.set_expert(fs::absolute(expert).string());
    const std::string bytes = ReadFileBytes(spec.expert());
    spec.set_expert_crc64(Crc64(bytes));
    // Also the older field, which an older worker checks (a weaker check:
    // the same value for every intact checkpoint).
    spec.set_expert_crc32(Crc32(bytes));
  }
  // Robot, layouts, CRC: throws naming the file.
  const JobExpert job_expert = LoadJobExpert(spec.expert(), *model);
  const double control_hz = 1.0 / job_expert.env_config.control_dt();
  if (std::abs(lib->fps() - control_hz) > 1e-6) {
    ThrowError("--motions: {}: library fps {} differs from the expert env's control rate {} Hz (rollouts step the "
               "reference once per control step: resample the library)",
               motions, lib->fps(), control_hz);
  }
  SearchSettings settings;
  settings.window_s = window;
  settings.grid_kg = ParseLoadGrid(grid);
  settings.ramp_s = ramp;
  settings.method = ParseMethod(method);
  ValidateSearchSettings(settings, job_expert.env_config.control_dt());
  spec.set_window_s(window);
  spec.set_load_grid(FormatLoadGrid(settings.grid_kg));
  spec.set_ramp_s(ramp);
  spec.set_method(MethodName(settings.method));
  return spec;
}

FarmClient::FarmClient(transport::Bus& bus, std::string requester) : requester_(std::move(requester)) {
  std::random_device rd;
  next_id_ = (static_cast<uint64_t>(rd()) << 32) | rd();
  requests_ = bus.CreateWriter(kControlTopic, FarmQos());
  replies_ = bus.CreateReader(kControlReplyTopic, FarmQos());
}

ControlReply FarmClient::Call(ControlRequest request, double timeout_s) {
  request.set_requester(requester_);
  request.set_request_id(++next_id_);
  timed_out_ = true;  // until a reply comes
  using Clock = std::chrono::steady_clock;
  const Clock::time_point deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(timeout_s));
  // Discovery is asynchronous: wait for the coordinator's reader, and for
  // its reply writer to have matched our reader (a volatile reply written
  // before that would be lost).
  while (requests_->matched_readers() == 0 || replies_->matched_writers() == 0) {
    if (Clock::now() > deadline) {
      ThrowError("no labeler coordinator answered within {} s (is `labeler coordinator` running on this DDS domain?)",
                 timeout_s);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the match is seen on both sides
  // At least once: the request is resent (same request_id) until a reply
  // comes; the coordinator answers a repeat from its reply cache, so a
  // resent SUBMIT never makes a second job.
  const std::string bytes = request.SerializeAsString();
  transport::Sample s;
  while (Clock::now() < deadline) {
    if (!requests_->Write(requester_, bytes)) ThrowError("the coordinator is not taking requests");
    const Clock::time_point resend = std::min<Clock::time_point>(deadline, Clock::now() + std::chrono::seconds(2));
    while (Clock::now() < resend) {
      if (!replies_->Take(&s, 0.05)) continue;
      ControlReply reply;
      if (!reply.ParseFromString(s.payload) || reply.requester() != requester_ ||
          reply.request_id() != request.request_id()) {
        continue;
      }
      timed_out_ = false;
      if (!reply.error().empty()) ThrowError("{}", reply.error());
      return reply;
    }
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

std::string NewSubmitKey() {
  std::random_device rd;
  std::string key;
  for (int i = 0; i < 4; ++i) key += fmt::format("{:08x}", static_cast<uint32_t>(rd()));
  return key;
}

std::string FormatJobStatus(const JobStatus& s) {
  constexpr int kWidth = 30;
  const int filled = s.total() > 0 ? static_cast<int>(kWidth * static_cast<double>(s.done()) / s.total()) : 0;
  std::string bar(filled, '#');
  bar += std::string(kWidth - filled, '.');
  std::string eta = "-";
  if (s.state() == "done" || s.state() == "failed" || s.state() == "cancelled") {
    eta = s.state();
  } else if (s.windows_per_second() > 0) {
    eta = fmt::format("{:.0f}s", (s.total() - s.done() - s.failed()) / s.windows_per_second());
  }
  std::string line = fmt::format(
      "{} {:<9} [{}] {}/{} windows  {:.2f}/s  ETA {}  (leased {}, failed {}, duplicates {}, rollouts {})", s.job_id(),
      s.state(), bar, s.done(), s.total(), s.windows_per_second(), eta, s.leased(), s.failed(), s.duplicates(),
      s.rollouts());
  for (const auto& f : s.failures()) line += "\n    failed: " + f;
  return line;
}

void WriteJobTracePlot(const LabelJobSpec& spec, const config::PayloadCapsFile& caps, const std::string& motion,
                       const std::string& out, const TracePlotOptions& options, size_t* num_samples) {
  if (fs::path(out).extension() != ".svg") {
    ThrowError("--out: '{}': the trace plot is written as SVG (name it .svg; convert with any SVG tool for PNG)", out);
  }
  if (!(options.progress >= 0 && options.progress <= 1)) {
    ThrowError("--progress: {}: expected WPC training progress p in [0, 1]", options.progress);
  }
  const config::PayloadCapsFile::MotionCaps* mc = nullptr;
  for (const auto& m : caps.motions()) {
    if (m.motion() == motion) mc = &m;
  }
  if (mc == nullptr) ThrowError("--motion: '{}' is not in the job's caps", motion);
  auto model = RobotModel::Load(spec.robot_spec());
  const auto job_expert = LoadJobExpert(spec.expert(), *model);
  const config::EnvConfig env =
      options.training_env.empty() ? job_expert.env_config : LoadEnvConfig(options.training_env);
  auto lib = MotionLibrary::Open(spec.motions());
  const int index = lib->Find(motion);
  if (index < 0) ThrowError("--motion: '{}' is not in {}", motion, spec.motions());
  auto set = lib->LoadSet({index});
  const std::vector<double> caps_kg(mc->cap_kg().begin(), mc->cap_kg().end());
  auto window_caps = std::make_shared<WindowCaps>(env.payload().global_cap_kg());
  window_caps->SetMotionCaps(motion, caps_kg);
  TraceSamplingOptions so;
  so.progress = options.progress;
  const auto samples = SampleTrainingLoads(env, model, (*set)[0], window_caps, job_expert.policy.get(), so);
  WriteCapTraceSvg(out, motion, caps_kg, caps.window_s(), samples);
  if (num_samples) *num_samples = samples.size();
}

}  // namespace heft::labeler
