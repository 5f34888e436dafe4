#include "heft/transport/unitree_dds.h"

#include <dds/dds.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstring>
#include <optional>

#include "heft/common/error.h"
#include "heft/transport/dds_config.h"
#include "heft/transport/dds_internal.h"
#include "unitree_hg.h"  // idlc's C types of unitree_hg.idl

namespace heft::unitree {
namespace {

using transport::internal::CheckDds;
using transport::internal::DdsParticipant;
using CLowCmd = unitree_hg_msg_dds__LowCmd_;
using CLowState = unitree_hg_msg_dds__LowState_;

static_assert(sizeof(CLowCmd{}.motor_cmd) / sizeof(CLowCmd{}.motor_cmd[0]) == kMotorSlots);
static_assert(sizeof(CLowState{}.motor_state) / sizeof(CLowState{}.motor_state[0]) == kMotorSlots);

template <typename A, typename B>
void CopyArray(const A& from, B& to) {
  static_assert(sizeof(from) / sizeof(from[0]) == sizeof(to) / sizeof(to[0]));
  std::copy(std::begin(from), std::end(from), std::begin(to));
}

// The plain structs and idlc's C types have the same member names, so one
// copy serves both directions (C arrays and std::arrays alike).
template <typename From, typename To>
void CopyLowCmd(const From& in, To& out) {
  out.mode_pr = in.mode_pr;
  out.mode_machine = in.mode_machine;
  for (int i = 0; i < kMotorSlots; ++i) {
    const auto& a = in.motor_cmd[i];
    auto& b = out.motor_cmd[i];
    b.mode = a.mode;
    b.q = a.q;
    b.dq = a.dq;
    b.tau = a.tau;
    b.kp = a.kp;
    b.kd = a.kd;
    b.reserve = a.reserve;
  }
  CopyArray(in.reserve, out.reserve);
  out.crc = in.crc;
}

template <typename From, typename To>
void CopyLowState(const From& in, To& out) {
  CopyArray(in.version, out.version);
  out.mode_pr = in.mode_pr;
  out.mode_machine = in.mode_machine;
  out.tick = in.tick;
  CopyArray(in.imu_state.quaternion, out.imu_state.quaternion);
  CopyArray(in.imu_state.gyroscope, out.imu_state.gyroscope);
  CopyArray(in.imu_state.accelerometer, out.imu_state.accelerometer);
  CopyArray(in.imu_state.rpy, out.imu_state.rpy);
  out.imu_state.temperature = in.imu_state.temperature;
  for (int i = 0; i < kMotorSlots; ++i) {
    const auto& a = in.motor_state[i];
    auto& b = out.motor_state[i];
    b.mode = a.mode;
    b.q = a.q;
    b.dq = a.dq;
    b.ddq = a.ddq;
    b.tau_est = a.tau_est;
    CopyArray(a.temperature, b.temperature);
    b.vol = a.vol;
    CopyArray(a.sensor, b.sensor);
    b.motorstate = a.motorstate;
    CopyArray(a.reserve, b.reserve);
  }
  CopyArray(in.wireless_remote, out.wireless_remote);
  CopyArray(in.reserve, out.reserve);
  out.crc = in.crc;
}

CLowCmd ToC(const LowCmd& in) {
  CLowCmd out{};
  CopyLowCmd(in, out);
  return out;
}
LowCmd FromC(const CLowCmd& in) {
  LowCmd out;
  CopyLowCmd(in, out);
  return out;
}
CLowState ToC(const LowState& in) {
  CLowState out{};
  CopyLowState(in, out);
  return out;
}
LowState FromC(const CLowState& in) {
  LowState out;
  CopyLowState(in, out);
  return out;
}

void CheckTopicName(const std::string& field, const std::string& name) {
  if (name.empty()) ThrowError("unitree DDS: field {}: must name a topic", field);
  for (char c : name) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '/';
    if (!ok) ThrowError("unitree DDS: field {}: value '{}': a topic name holds letters, digits, '_' and '/'", field, name);
  }
}

}  // namespace

void ValidateDdsOptions(const DdsOptions& options) {
  if (options.interface_name.empty()) {
    ThrowError(
        "unitree DDS: field interface: must name the network interface of the robot's link (e.g. the robot PC's "
        "wired interface; 'lo' in tests): heft never lets Cyclone pick one");
  }
  if (options.domain_id < 0 || options.domain_id > 232) {
    ThrowError("unitree DDS: field domain_id: value {}: expected 0..232 (Unitree robots use 0)", options.domain_id);
  }
  CheckTopicName("lowcmd_topic", options.lowcmd_topic);
  CheckTopicName("lowstate_topic", options.lowstate_topic);
  if (options.lowcmd_topic == options.lowstate_topic) {
    ThrowError("unitree DDS: fields lowcmd_topic and lowstate_topic: both '{}'", options.lowcmd_topic);
  }
  if (options.reader_depth < 1) {
    ThrowError("unitree DDS: field reader_depth: value {}: expected >= 1", options.reader_depth);
  }
}

struct LowLevelEndpoint::Impl {
  std::shared_ptr<DdsParticipant> participant;
  dds_entity_t cmd_topic = 0, state_topic = 0;
  dds_entity_t writer = 0, reader = 0;
  dds_entity_t waitset = 0, condition = 0;
  std::string reader_topic, writer_topic;

  ~Impl() {
    if (waitset > 0) dds_delete(waitset);
    if (condition > 0) dds_delete(condition);
    if (reader > 0) dds_delete(reader);
    if (writer > 0) dds_delete(writer);
    if (cmd_topic > 0) dds_delete(cmd_topic);
    if (state_topic > 0) dds_delete(state_topic);
  }
};

LowLevelEndpoint::LowLevelEndpoint(const DdsOptions& options, LowLevelRole role)
    : options_(options), role_(role), impl_(std::make_unique<Impl>()) {
  ValidateDdsOptions(options_);
  transport::DdsNetworkOptions net;
  net.interface_name = options_.interface_name;
  net.peers = options_.peers;
  net.allow_multicast = options_.allow_multicast;
  impl_->participant = std::make_shared<DdsParticipant>(options_.domain_id, transport::DdsConfigXml(net));
  const dds_entity_t pp = impl_->participant->handle();
  impl_->cmd_topic = CheckDds(dds_create_topic(pp, &unitree_hg_msg_dds__LowCmd__desc, options_.lowcmd_topic.c_str(),
                                               nullptr, nullptr),
                              "dds_create_topic", "topic", options_.lowcmd_topic);
  impl_->state_topic = CheckDds(dds_create_topic(pp, &unitree_hg_msg_dds__LowState__desc,
                                                 options_.lowstate_topic.c_str(), nullptr, nullptr),
                                "dds_create_topic", "topic", options_.lowstate_topic);
  const bool controller = role_ == LowLevelRole::kController;
  impl_->writer_topic = controller ? options_.lowcmd_topic : options_.lowstate_topic;
  impl_->reader_topic = controller ? options_.lowstate_topic : options_.lowcmd_topic;

  if (!options_.read_only) {
    dds_qos_t* wq = dds_create_qos();
    dds_qset_reliability(wq, DDS_RELIABILITY_RELIABLE, DDS_MSECS(10));
    dds_qset_history(wq, DDS_HISTORY_KEEP_LAST, 1);
    dds_qset_durability(wq, DDS_DURABILITY_VOLATILE);
    impl_->writer = dds_create_writer(pp, controller ? impl_->cmd_topic : impl_->state_topic, wq, nullptr);
    dds_delete_qos(wq);
    CheckDds(impl_->writer, "dds_create_writer", "topic", impl_->writer_topic);
  }

  dds_qos_t* rq = dds_create_qos();
  dds_qset_reliability(rq, DDS_RELIABILITY_BEST_EFFORT, 0);
  dds_qset_history(rq, DDS_HISTORY_KEEP_LAST, options_.reader_depth);
  dds_qset_durability(rq, DDS_DURABILITY_VOLATILE);
  impl_->reader = dds_create_reader(pp, controller ? impl_->state_topic : impl_->cmd_topic, rq, nullptr);
  dds_delete_qos(rq);
  CheckDds(impl_->reader, "dds_create_reader", "topic", impl_->reader_topic);
  impl_->condition = CheckDds(dds_create_readcondition(impl_->reader, DDS_ANY_STATE), "dds_create_readcondition",
                              "topic", impl_->reader_topic);
  impl_->waitset = CheckDds(dds_create_waitset(pp), "dds_create_waitset", "topic", impl_->reader_topic);
  CheckDds(dds_waitset_attach(impl_->waitset, impl_->condition, 0), "dds_waitset_attach", "topic",
           impl_->reader_topic);
}

LowLevelEndpoint::~LowLevelEndpoint() = default;

void LowLevelEndpoint::Write(const LowCmd& cmd) {
  if (role_ != LowLevelRole::kController) ThrowError("unitree DDS: the robot side does not write {}", impl_->writer_topic);
  if (impl_->writer <= 0) ThrowError("unitree DDS: read-only endpoint: nothing is written on {}", impl_->writer_topic);
  const CLowCmd c = ToC(cmd);
  CheckDds(dds_write(impl_->writer, &c), "dds_write", "topic", impl_->writer_topic);
}

void LowLevelEndpoint::Write(const LowState& state) {
  if (role_ != LowLevelRole::kRobot) ThrowError("unitree DDS: the controller side does not write {}", impl_->writer_topic);
  if (impl_->writer <= 0) ThrowError("unitree DDS: read-only endpoint: nothing is written on {}", impl_->writer_topic);
  const CLowState c = ToC(state);
  CheckDds(dds_write(impl_->writer, &c), "dds_write", "topic", impl_->writer_topic);
}

namespace {

template <typename C, typename T>
size_t TakeAll(dds_entity_t reader, const std::string& topic, std::vector<T>* out, std::vector<int64_t>* source_ns) {
  constexpr int kBatch = 8;
  size_t taken = 0;
  for (;;) {
    C samples[kBatch] = {};
    void* ptrs[kBatch];
    dds_sample_info_t infos[kBatch];
    for (int i = 0; i < kBatch; ++i) ptrs[i] = &samples[i];
    const dds_return_t n = CheckDds(dds_take(reader, ptrs, infos, kBatch, kBatch), "dds_take", "topic", topic);
    for (int i = 0; i < n; ++i) {
      if (!infos[i].valid_data) continue;
      out->push_back(FromC(samples[i]));
      if (source_ns != nullptr) source_ns->push_back(infos[i].source_timestamp);
      ++taken;
    }
    if (n < kBatch) return taken;
  }
}

}  // namespace

size_t LowLevelEndpoint::TakeCommands(std::vector<LowCmd>* out, std::vector<int64_t>* source_ns) {
  if (role_ != LowLevelRole::kRobot) ThrowError("unitree DDS: the controller side does not read {}", impl_->reader_topic);
  return TakeAll<CLowCmd>(impl_->reader, impl_->reader_topic, out, source_ns);
}

size_t LowLevelEndpoint::TakeStates(std::vector<LowState>* out, std::vector<int64_t>* source_ns) {
  if (role_ != LowLevelRole::kController) ThrowError("unitree DDS: the robot side does not read {}", impl_->reader_topic);
  return TakeAll<CLowState>(impl_->reader, impl_->reader_topic, out, source_ns);
}

bool LowLevelEndpoint::WaitForData(double timeout_s) {
  const dds_duration_t timeout =
      timeout_s <= 0 ? 0 : static_cast<dds_duration_t>(std::llround(std::min(timeout_s, 1e6) * 1e9));
  const dds_return_t rc = dds_waitset_wait(impl_->waitset, nullptr, 0, timeout);
  CheckDds(rc, "dds_waitset_wait", "topic", impl_->reader_topic);
  return rc > 0;
}

int LowLevelEndpoint::matched_readers() const {
  if (impl_->writer <= 0) return 0;
  dds_publication_matched_status_t s{};
  CheckDds(dds_get_publication_matched_status(impl_->writer, &s), "dds_get_publication_matched_status", "topic",
           impl_->writer_topic);
  return static_cast<int>(s.current_count);
}

int LowLevelEndpoint::matched_writers() const {
  dds_subscription_matched_status_t s{};
  CheckDds(dds_get_subscription_matched_status(impl_->reader, &s), "dds_get_subscription_matched_status", "topic",
           impl_->reader_topic);
  return static_cast<int>(s.current_count);
}

}  // namespace heft::unitree
