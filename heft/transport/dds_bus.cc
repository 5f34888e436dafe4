#include "heft/transport/dds_bus.h"

#include <dds/dds.h>
#include <dds/ddsi/ddsi_serdata.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <limits>
#include <map>
#include <mutex>

#include "heft/common/error.h"
#include "heft/common/text_proto.h"
#include "heft/transport/dds_internal.h"
#include "keyed_blob.h"

namespace heft::transport {
namespace internal {
namespace {

// The DDSI port of domain d is 7400 + 250 d, which must fit in 16 bits.
constexpr int kMaxDomainId = 232;

struct DomainEntry {
  dds_entity_t domain = 0;  // 0: not created by us (implicit, from CYCLONEDDS_URI)
  int participants = 0;
};

// Leaked on purpose: a Bus destroyed during static destruction still finds it.
std::mutex& RegistryMutex() {
  static auto* mu = new std::mutex;
  return *mu;
}
std::map<int, DomainEntry>& Registry() {
  static auto* domains = new std::map<int, DomainEntry>;
  return *domains;
}

dds_duration_t ToDdsDuration(double seconds) {
  if (!(seconds > 0)) return 0;
  if (seconds > 1e9) return DDS_INFINITY;
  return static_cast<dds_duration_t>(std::llround(seconds * 1e9));
}

}  // namespace

DdsParticipant::DdsParticipant(int domain_id, const std::optional<std::string>& config) : domain_id_(domain_id) {
  if (domain_id < 0 || domain_id > kMaxDomainId) {
    ThrowError("DDS domain id {} is outside [0, {}]", domain_id, kMaxDomainId);
  }
  std::lock_guard<std::mutex> lock(RegistryMutex());
  auto& domains = Registry();
  auto& entry = domains[domain_id];
  const bool first = entry.participants == 0;
  if (first) {
    if (config) {
      const dds_entity_t d = dds_create_domain(static_cast<dds_domainid_t>(domain_id), config->c_str());
      // PRECONDITION_NOT_MET: the domain exists already, created outside heft
      // (a plain dds_create_participant); join it as it is.
      if (d < 0 && d != DDS_RETCODE_PRECONDITION_NOT_MET) {
        domains.erase(domain_id);
        ThrowError(
            "DDS domain {}: dds_create_domain failed: {} (check the XML config; Cyclone logs the offending "
            "element on stderr)",
            domain_id, dds_strretcode(d));
      }
      entry.domain = d > 0 ? d : 0;
    } else {
      const char* uri = std::getenv("CYCLONEDDS_URI");
      if (uri == nullptr || *uri == '\0') {
        domains.erase(domain_id);
        ThrowError(
            "DDS domain {}: CYCLONEDDS_URI is not set, and Cyclone's default would pick the machine's external "
            "interface: pass a config to MakeDdsBus or call EnsureDdsConfig(\"configs/dds/loopback.xml\")",
            domain_id);
      }
    }
  }
  handle_ = dds_create_participant(static_cast<dds_domainid_t>(domain_id), nullptr, nullptr);
  if (handle_ < 0) {
    const dds_return_t rc = handle_;
    if (first) {
      if (entry.domain > 0) dds_delete(entry.domain);
      domains.erase(domain_id);
    }
    ThrowError(
        "DDS domain {}: dds_create_participant failed: {} (bad CYCLONEDDS_URI config, missing interface, or "
        "more participants than MaxAutoParticipantIndex allows)",
        domain_id, dds_strretcode(rc));
  }
  ++entry.participants;
}

DdsParticipant::~DdsParticipant() {
  dds_delete(handle_);
  std::lock_guard<std::mutex> lock(RegistryMutex());
  auto& domains = Registry();
  auto it = domains.find(domain_id_);
  if (it == domains.end()) return;
  if (--it->second.participants == 0) {
    if (it->second.domain > 0) dds_delete(it->second.domain);
    domains.erase(it);
  }
}

dds_qos_t* MakeDdsQos(const TopicQos& qos) {
  dds_qos_t* q = dds_create_qos();
  if (qos.reliability == Reliability::kReliable) {
    dds_qset_reliability(q, DDS_RELIABILITY_RELIABLE, ToDdsDuration(qos.max_blocking_s));
  } else {
    dds_qset_reliability(q, DDS_RELIABILITY_BEST_EFFORT, 0);
  }
  dds_qset_durability(
      q, qos.durability == Durability::kTransientLocal ? DDS_DURABILITY_TRANSIENT_LOCAL : DDS_DURABILITY_VOLATILE);
  if (qos.history_depth == 0) {
    // On the reader this is the queue that, when full, holds back the writers
    // (dds_bus.h); Cyclone's keep-all writers wait on WhcHigh bytes instead.
    dds_qset_history(q, DDS_HISTORY_KEEP_ALL, 0);
    dds_qset_resource_limits(q, qos.max_queued_samples, DDS_LENGTH_UNLIMITED, qos.max_queued_samples);
  } else {
    dds_qset_history(q, DDS_HISTORY_KEEP_LAST, qos.history_depth);
  }
  return q;
}

dds_return_t CheckDds(dds_return_t rc, const char* call, const std::string& what, const std::string& topic) {
  if (rc < 0) ThrowError("DDS {} '{}': {} failed: {}", what, topic, call, dds_strretcode(rc));
  return rc;
}

}  // namespace internal

namespace {

using Clock = std::chrono::steady_clock;
using internal::CheckDds;
using internal::DdsParticipant;

void CheckQos(const std::string& topic, const TopicQos& qos) {
  if (qos.history_depth < 0) ThrowError("DDS topic '{}': history_depth {} is negative", topic, qos.history_depth);
  if (qos.history_depth == 0 && qos.max_queued_samples < 1) {
    ThrowError("DDS topic '{}': max_queued_samples {} must be >= 1 for keep-all", topic, qos.max_queued_samples);
  }
  if (!(qos.max_blocking_s >= 0)) {
    ThrowError("DDS topic '{}': max_blocking_s {} is negative", topic, qos.max_blocking_s);
  }
}

// One taken serialized sample, unreferenced on every path out of Take.
class SerdataRef {
 public:
  explicit SerdataRef(ddsi_serdata* data) : data_(data) {}
  ~SerdataRef() {
    if (data_ != nullptr) ddsi_serdata_unref(data_);
  }
  SerdataRef(const SerdataRef&) = delete;
  SerdataRef& operator=(const SerdataRef&) = delete;

 private:
  ddsi_serdata* data_;
};

// A KeyedBlob read straight from its serialized form `cdr` (4-byte
// encapsulation header first). The layout, the same in XCDR1 and XCDR2 for
// this @final type: uint32 key length (with its NUL), the key, padding to 4
// (relative to the end of the header), uint32 payload length, the payload.
// Cyclone has put a received sample in native byte order and checked its
// lengths against the type; this checks them again rather than trust it.
// Returns false (nothing assigned) if `cdr` is not plain native-order CDR
// of that layout.
bool ParseKeyedBlob(const unsigned char* cdr, size_t size, Sample* sample) {
#if __BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__
  constexpr unsigned char kCdr1 = 0x01, kCdr2 = 0x07;  // CDR_LE, CDR2_LE
#else
  constexpr unsigned char kCdr1 = 0x00, kCdr2 = 0x06;  // CDR_BE, CDR2_BE
#endif
  constexpr size_t kHeader = 4;
  if (size < kHeader + 4 || cdr[0] != 0 || (cdr[1] != kCdr1 && cdr[1] != kCdr2)) return false;
  auto read_u32 = [&](size_t off) {
    uint32_t v;
    std::memcpy(&v, cdr + off, sizeof v);
    return v;
  };
  size_t off = kHeader;
  const uint32_t key_size = read_u32(off);
  off += 4;
  if (key_size == 0 || key_size > size - off || cdr[off + key_size - 1] != '\0') return false;
  const size_t key_off = off;
  off += key_size;
  off = kHeader + ((off - kHeader + 3) & ~size_t{3});
  if (off > size || size - off < 4) return false;
  const uint32_t payload_size = read_u32(off);
  off += 4;
  if (payload_size > size - off) return false;
  sample->key.assign(reinterpret_cast<const char*>(cdr + key_off), key_size - 1);
  sample->payload.assign(reinterpret_cast<const char*>(cdr + off), payload_size);
  return true;
}

// The key and payload of a taken sample. Reads the serialized form in place
// (ParseKeyedBlob), so the payload is copied once, into `sample`. dds_take
// would first deserialize it into a loaned sample (a payload-sized
// allocation and copy) for Take to copy again: with 10 MB chunks between two
// processes on lo that halved the Bus's throughput against a raw dds_take
// loop (about 1.2 vs 2.3 GB/s; `heft bench cluster`). A form it does not
// know is deserialized the ordinary way.
void CopyOut(ddsi_serdata* data, const std::string& topic, Sample* sample) {
  const uint32_t size = ddsi_serdata_size(data);
  ddsrt_iovec_t ref;
  ddsi_serdata* held = ddsi_serdata_to_ser_ref(data, 0, size, &ref);
  const bool parsed = ParseKeyedBlob(static_cast<const unsigned char*>(ref.iov_base), ref.iov_len, sample);
  ddsi_serdata_to_ser_unref(held, &ref);
  if (parsed) return;
  heft_transport_idl_KeyedBlob blob{};  // zeroed: deserializing allocates the key and payload
  const bool ok = ddsi_serdata_to_sample(data, &blob, nullptr, nullptr);
  if (ok) {
    sample->key.assign(blob.key != nullptr ? blob.key : "");
    sample->payload.assign(reinterpret_cast<const char*>(blob.payload._buffer), blob.payload._length);
  }
  dds_sample_free(&blob, &heft_transport_idl_KeyedBlob_desc, DDS_FREE_CONTENTS);
  if (!ok) ThrowError("DDS topic '{}': a sample of {} bytes does not deserialize", topic, size);
}

class DdsWriter : public Writer {
 public:
  DdsWriter(std::shared_ptr<DdsParticipant> participant, dds_entity_t topic_entity, std::string topic,
            const TopicQos& qos)
      : participant_(std::move(participant)), topic_(std::move(topic)) {
    dds_qos_t* q = internal::MakeDdsQos(qos);
    writer_ = dds_create_writer(participant_->handle(), topic_entity, q, nullptr);
    dds_delete_qos(q);
    CheckDds(writer_, "dds_create_writer", "topic", topic_);
  }
  ~DdsWriter() override { dds_delete(writer_); }

  bool Write(std::string_view key, std::string_view payload) override {
    if (payload.size() > std::numeric_limits<uint32_t>::max()) {
      ThrowError("DDS topic '{}': payload of {} bytes exceeds the 4 GiB sequence limit", topic_, payload.size());
    }
    std::string key_z(key);  // the IDL string is NUL-terminated
    heft_transport_idl_KeyedBlob blob{};
    blob.key = key_z.data();
    // dds_write serializes and never frees or modifies the sample.
    blob.payload._buffer = reinterpret_cast<uint8_t*>(const_cast<char*>(payload.data()));
    blob.payload._length = static_cast<uint32_t>(payload.size());
    blob.payload._maximum = blob.payload._length;
    blob.payload._release = false;
    const dds_return_t rc = dds_write(writer_, &blob);
    if (rc == DDS_RETCODE_TIMEOUT) return false;  // back-pressure outlasted max_blocking_time; not sent
    CheckDds(rc, "dds_write", "topic", topic_);
    return true;
  }

  int matched_readers() const override {
    dds_publication_matched_status_t status;
    CheckDds(dds_get_publication_matched_status(writer_, &status), "dds_get_publication_matched_status", "topic",
             topic_);
    return static_cast<int>(status.current_count);
  }
  const std::string& topic() const override { return topic_; }

 private:
  std::shared_ptr<DdsParticipant> participant_;  // outlives writer_
  std::string topic_;
  dds_entity_t writer_ = 0;
};

class DdsReader : public Reader {
 public:
  DdsReader(std::shared_ptr<DdsParticipant> participant, dds_entity_t topic_entity, std::string topic,
            const TopicQos& qos)
      : participant_(std::move(participant)), topic_(std::move(topic)) {
    dds_qos_t* q = internal::MakeDdsQos(qos);
    reader_ = dds_create_reader(participant_->handle(), topic_entity, q, nullptr);
    dds_delete_qos(q);
    CheckDds(reader_, "dds_create_reader", "topic", topic_);
    // From here on the destructor does not run if we throw: clean up by hand.
    try {
      condition_ =
          CheckDds(dds_create_readcondition(reader_, DDS_ANY_STATE), "dds_create_readcondition", "topic", topic_);
      waitset_ = CheckDds(dds_create_waitset(participant_->handle()), "dds_create_waitset", "topic", topic_);
      CheckDds(dds_waitset_attach(waitset_, condition_, 0), "dds_waitset_attach", "topic", topic_);
    } catch (...) {
      if (waitset_ > 0) dds_delete(waitset_);
      dds_delete(reader_);
      throw;
    }
  }
  ~DdsReader() override {
    dds_delete(waitset_);
    dds_delete(reader_);  // and its read condition
  }

  bool Take(Sample* sample, double timeout_s) override {
    std::lock_guard<std::mutex> lock(mu_);
    const auto deadline = Clock::now() + std::chrono::duration<double>(std::max(0.0, timeout_s));
    for (;;) {
      ddsi_serdata* data = nullptr;
      dds_sample_info_t info;
      const dds_return_t n =
          CheckDds(dds_takecdr(reader_, &data, 1, &info, DDS_ANY_STATE), "dds_takecdr", "topic", topic_);
      if (n > 0) {
        SerdataRef held(data);
        // Invalid samples only report an instance state change (its writer
        // left or disposed it): not data, keep looking.
        if (info.valid_data) {
          CopyOut(data, topic_, sample);
          return true;
        }
        continue;
      }
      const auto left = std::chrono::duration_cast<std::chrono::nanoseconds>(deadline - Clock::now()).count();
      if (left <= 0) return false;
      CheckDds(dds_waitset_wait(waitset_, nullptr, 0, left), "dds_waitset_wait", "topic", topic_);
    }
  }

  int matched_writers() const override {
    dds_subscription_matched_status_t status;
    CheckDds(dds_get_subscription_matched_status(reader_, &status), "dds_get_subscription_matched_status", "topic",
             topic_);
    return static_cast<int>(status.current_count);
  }
  const std::string& topic() const override { return topic_; }

 private:
  std::shared_ptr<DdsParticipant> participant_;  // outlives reader_ and waitset_
  std::string topic_;
  dds_entity_t reader_ = 0;
  dds_entity_t condition_ = 0;
  dds_entity_t waitset_ = 0;
  std::mutex mu_;  // one Take at a time: they share the waitset
};

class DdsBus : public Bus {
 public:
  explicit DdsBus(std::shared_ptr<DdsParticipant> participant) : participant_(std::move(participant)) {}

  std::unique_ptr<Writer> CreateWriter(const std::string& topic, const TopicQos& qos) override {
    CheckQos(topic, qos);
    return std::make_unique<DdsWriter>(participant_, TopicEntity(topic), topic, qos);
  }
  std::unique_ptr<Reader> CreateReader(const std::string& topic, const TopicQos& qos) override {
    CheckQos(topic, qos);
    return std::make_unique<DdsReader>(participant_, TopicEntity(topic), topic, qos);
  }
  std::string Describe() const override { return fmt::format("dds domain {}", participant_->domain_id()); }

 private:
  // One topic entity per name, created on first use; the participant owns it.
  dds_entity_t TopicEntity(const std::string& topic) {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = topics_.find(topic);
    if (it != topics_.end()) return it->second;
    const dds_entity_t t = CheckDds(
        dds_create_topic(participant_->handle(), &heft_transport_idl_KeyedBlob_desc, topic.c_str(), nullptr, nullptr),
        "dds_create_topic", "topic", topic);
    topics_.emplace(topic, t);
    return t;
  }

  std::shared_ptr<DdsParticipant> participant_;
  std::mutex mu_;  // guards topics_
  std::map<std::string, dds_entity_t> topics_;
};

}  // namespace

std::unique_ptr<Bus> MakeDdsBus(int domain_id) {
  return std::make_unique<DdsBus>(std::make_shared<DdsParticipant>(domain_id, std::nullopt));
}

std::unique_ptr<Bus> MakeDdsBus(int domain_id, const std::string& config_xml_or_file) {
  const auto first = config_xml_or_file.find_first_not_of(" \t\r\n");
  const bool is_xml = first != std::string::npos && config_xml_or_file[first] == '<';
  const std::string xml = is_xml ? config_xml_or_file : ReadFileOrThrow(config_xml_or_file);
  return std::make_unique<DdsBus>(std::make_shared<DdsParticipant>(domain_id, xml));
}

std::string EnsureDdsConfig(const std::string& path) {
  const char* uri = std::getenv("CYCLONEDDS_URI");
  if (uri != nullptr && *uri != '\0') return uri;
  std::error_code ec;
  const auto absolute = std::filesystem::absolute(path, ec);
  if (ec || !std::filesystem::is_regular_file(absolute)) {
    ThrowError("DDS config '{}': no such file (CYCLONEDDS_URI is unset, so this file was to configure Cyclone)", path);
  }
  const std::string value = "file://" + absolute.lexically_normal().string();
  setenv("CYCLONEDDS_URI", value.c_str(), 1);
  return value;
}

}  // namespace heft::transport
