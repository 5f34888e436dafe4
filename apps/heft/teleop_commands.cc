#include "apps/heft/teleop_commands.h"

#include <chrono>
#include <cstdio>
#include <thread>
#include <filesystem>
#include <vector>

#include "apps/heft/commands.h"
#include "heft/cluster/stop_signal.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/npz.h"
#include "heft/robot/mjcf_import.h"
#include "heft/teleop/sim_robot.h"
#include "heft/teleop/vr_stream.h"
#include "heft/transport/lcm_channels.h"
#include "heft/transport/lcm_endpoint.h"
#include "heft/transport/lcm_messages.h"

namespace heft::cli {

int RobotSim(const RobotSimOptions& options) {
  const auto& stop = cluster::InstallStopSignals();
  auto robot = RobotModel::Load(RobotSpecPath(options.robot));
  SimRobotOptions sim;
  sim.lcm_url = options.lcm_url;
  sim.command_timeout_ms = options.command_timeout_ms;
  sim.gantry_s = options.gantry_s;
  sim.duration_s = options.duration_s;
  if (options.interface == "unitree") {
    sim.interface = SimRobotInterface::kUnitree;
    sim.dds.interface_name = options.dds_interface;
    sim.dds.domain_id = options.dds_domain;
    sim.dds.peers = options.dds_peers;
    sim.mode_machine = options.mode_machine;
    if (options.dds_interface.empty()) {
      ThrowError("--interface unitree needs --dds-interface (the network interface; 'lo' on this machine)");
    }
  } else if (options.interface != "lcm") {
    ThrowError("--interface '{}': expected lcm or unitree", options.interface);
  }
  const SimRobotSummary summary = RunSimRobot(robot, sim, stop);
  std::printf("robot sim: %s\n", summary.Describe().c_str());
  std::fflush(stdout);
  return 0;
}

int RobotImport(const std::string& mjcf, const std::string& out_dir, const std::string& name) {
  const MjcfImportReport report = ImportMjcf(mjcf, out_dir, name);
  std::printf("%s", report.Describe().c_str());
  std::printf("report: %s\n", report.report_out.c_str());
  return 0;
}

int VrReplay(const VrReplayCliOptions& options) {
  namespace fs = std::filesystem;
  const auto& stop = cluster::InstallStopSignals();
  if (!fs::exists(options.file)) ThrowError("{}: no such file or library", options.file);
  VrReplayOptions replay;
  replay.channel = options.channel;
  replay.rate = options.rate;
  replay.loop = options.loop;
  LcmEndpoint lcm(options.lcm_url);
  VrReplaySummary summary;
  const bool is_library = fs::is_directory(options.file);
  const bool is_npz = fs::path(options.file).extension() == ".npz";
  if (is_library || is_npz) {
    std::shared_ptr<const Clip> clip;
    std::shared_ptr<const RobotModel> robot;
    if (is_library) {
      auto library = MotionLibrary::Open(options.file);
      if (library->size() == 0) ThrowError("{}: the library has no clips", options.file);
      const int index = options.clip.empty() ? 0 : library->Find(options.clip);
      if (index < 0) ThrowError("{}: --clip '{}': no such clip", options.file, options.clip);
      robot = RobotModel::Load(RobotSpecPath(options.robot.empty() ? library->robot() : options.robot));
      const ReferenceMotion motion = library->Load(static_cast<size_t>(index));
      clip = options.clean ? motion.clean : motion.raw;
    } else {
      if (options.robot.empty()) ThrowError("{}: --robot is required for .npz files", options.file);
      robot = RobotModel::Load(RobotSpecPath(options.robot));
      clip = std::make_shared<Clip>(ReadNpz(options.file, robot.get()));
    }
    const VrTrackerMap trackers = MakeVrTrackerMap(*robot, *clip, !options.three_point);
    GetLogger("vr_replay")->info("{}: clip '{}', {} frames at {:.1f} Hz x {:.2f} on {} ({})", options.file,
                                 clip->name, clip->num_frames, clip->fps, options.rate, options.channel, lcm.url());
    summary = ReplayClip(lcm, *clip, trackers, replay, stop);
  } else {
    GetLogger("vr_replay")->info("{}: LCM log, channel {} x {:.2f} ({})", options.file, options.channel,
                                 options.rate, lcm.url());
    summary = ReplayLcmLog(lcm, options.file, replay, stop);
  }
  std::printf("vr replay: %s\n", summary.Describe().c_str());
  std::fflush(stdout);
  return 0;
}

int TeleopMode(const TeleopModeOptions& options) {
  const std::vector<std::string> names = {"passive", "standby", "policy", "damping"};
  heft_lcm::mode_request_t r{};
  r.timestamp_us = RealtimeNowUs();
  r.seq = r.timestamp_us;
  r.source = options.source;
  r.estop = options.mode == "estop";
  r.mode = r.estop ? heft_lcm::mode_request_t::DAMPING : -1;
  for (size_t i = 0; i < names.size(); ++i) {
    if (options.mode == names[i]) r.mode = static_cast<int8_t>(i);
  }
  if (r.mode < 0) ThrowError("mode '{}': expected passive, standby, policy, damping or estop", options.mode);
  LcmEndpoint lcm(options.lcm_url);
  // UDP may drop one datagram: an e-stop or damping request goes out 5
  // times over 40 ms (the gateway honors each; repeats change nothing).
  const int copies = r.mode == heft_lcm::mode_request_t::DAMPING ? 5 : 1;
  for (int i = 0; i < copies; ++i) {
    if (!lcm.Publish(lcm_channels::kModeRequest, r)) ThrowError("{}: could not publish the request", lcm.url());
    if (i + 1 < copies) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::printf("sent %s (seq %lld) on %s\n", options.mode.c_str(), static_cast<long long>(r.seq), lcm.url().c_str());
  return 0;
}

}  // namespace heft::cli
