#include "heft/labeler/farm_worker.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <cstdlib>
#include <mutex>
#include <optional>
#include <random>
#include <set>
#include <thread>

#include "fmt/format.h"
#include "heft/common/checksum.h"
#include "heft/common/cpu_time.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/paths.h"
#include "heft/labeler/farm_topics.h"
#include "heft/motion/motion_library.h"
#include "heft/rl/checkpoint.h"
#include "heft/robot/robot_model.h"
#include "heft/sim/env_config.h"
#include "heft/transport/topics.h"
#include "heft/wpc/expert.h"
#include "heft/wpc/window_search.h"

namespace heft::labeler {
namespace {

using Clock = std::chrono::steady_clock;

}  // namespace

SearchSettings SearchSettingsOf(const LabelJobSpec& spec) {
  SearchSettings s;
  s.window_s = spec.window_s();
  s.grid_kg = ParseLoadGrid(spec.load_grid());
  s.ramp_s = spec.ramp_s();
  s.method = ParseMethod(spec.method());
  return s;
}

config::EnvConfig BuiltinExpertEnvConfig(const std::string& robot_name) {
  config::EnvConfig env = LoadEnvConfig(SourcePath("configs/env/" + robot_name + "_tracking.textproto"));
  env.mutable_pd()->set_gain_set(config::PdConfig::STANDBY);
  return env;
}

JobExpert LoadJobExpert(const std::string& expert, const RobotModel& robot) {
  JobExpert e;
  if ((e.policy = BuiltinExpert(expert))) {
    e.env_config = BuiltinExpertEnvConfig(robot.name());
  } else {
    auto loaded = LoadExpert(expert, robot);
    e.policy = loaded.policy;
    e.env_config = loaded.env_config;
  }
  return e;
}

void CheckJobExpertUnchanged(const LabelJobSpec& spec) {
  if (BuiltinExpert(spec.expert())) return;
  const std::string bytes = ReadFileBytes(spec.expert());
  if (spec.has_expert_crc64()) {
    const uint64_t now = Crc64(bytes);
    if (now != spec.expert_crc64()) {
      ThrowError("expert checkpoint {}: CRC-64 {:#018x}, the job recorded {:#018x} at submit: the checkpoint changed "
                 "since the job was submitted (resubmit the job to label with the new one)",
                 spec.expert(), now, spec.expert_crc64());
    }
    return;
  }
  // A job an older heft stored: its whole-file CRC-32 catches a corrupt or
  // foreign file, not another intact checkpoint.
  const uint32_t now = Crc32(bytes);
  if (now != spec.expert_crc32()) {
    ThrowError("expert checkpoint {}: CRC-32 {:#010x}, the job recorded {:#010x} at submit: the checkpoint changed "
               "since the job was submitted (resubmit the job to label with the new one)",
               spec.expert(), now, spec.expert_crc32());
  }
}

std::shared_ptr<ExpertPolicy> BuiltinExpert(const std::string& name) {
  if (name == "builtin:hold") return std::make_shared<HoldPoseExpert>();
  if (name == "builtin:reference") return std::make_shared<ReferencePoseExpert>();
  return nullptr;
}

struct FarmWorker::Impl {
  Impl(transport::Bus& b, const std::string& worker_id, const FarmWorkerOptions& o)
      : bus(b), identity(worker_id, cluster::Heartbeat::LABELER_WORKER), options(o) {
    requests = bus.CreateWriter(kLeaseRequestTopic, FarmQos());
    renewals = bus.CreateWriter(kLeaseRenewalTopic, FarmQos());
    results = bus.CreateWriter(kResultTopic, FarmQos());
    grants = bus.CreateReader(kLeaseGrantTopic, FarmWorkerQos());
    revocations = bus.CreateReader(kLeaseRevocationTopic, FarmWorkerQos());
    status = bus.CreateWriter(transport::kStatusTopic, transport::StatusQos());
    std::random_device rd;
    request_id = (static_cast<uint64_t>(rd()) << 32) | rd();
    // Fault injection (the raced-lease test): a worker that never hears its
    // revocations, like one cut off from the coordinator's messages.
    const char* ignore = std::getenv("HEFT_FAULT_IGNORE_REVOCATIONS");
    ignore_revocations = ignore != nullptr && std::string(ignore) == "1";
    // Fault injection (the chaos soak's self-test): a worker whose labels
    // are wrong, on the job's grid (the top load, or 0 where that is the
    // label).
    const char* wrong = std::getenv("HEFT_FAULT_WRONG_LABELS");
    wrong_labels = wrong != nullptr && std::string(wrong) == "1";
    for (const char* hook : {"HEFT_FAULT_IGNORE_REVOCATIONS", "HEFT_FAULT_WRONG_LABELS"}) {
      if (const char* v = std::getenv(hook); v != nullptr && *v != '\0') {
        if (std::string(v) != "1") ThrowError("{}={}: a fault-injection hook is 1 or unset", hook, v);
        GetLogger("labeler")->warn("{}=1: fault injection is on in this worker (tests only)", hook);
      }
    }
  }

  // The labeler of one motion of `job`. The job's robot, library index,
  // expert and rollout env load once per job; a motion's clip once per
  // motion (leases come in task order, so a motion's windows follow each
  // other): a worker never holds a whole library in memory. Cached by job
  // id and spec: a coordinator on a fresh store hands out job-0001 again.
  WindowLabeler& LabelerFor(const std::string& job, const LabelJobSpec& spec, int motion) {
    const std::string key = job + '\0' + spec.SerializeAsString();
    if (labeler && labeler_key == key && labeler_motion == motion) return *labeler;
    const auto t0 = Clock::now();
    struct AddTime {
      double& total;
      Clock::time_point t0;
      ~AddTime() { total += std::chrono::duration<double>(Clock::now() - t0).count(); }
    } add_time{counters.load_seconds, t0};
    // The same job, another motion: the rollout env stays (building one per
    // motion, its MuJoCo data for every grid load, cost the farm about 6% of
    // its CPU).
    const bool same_job = labeler && labeler_key == key;
    if (!same_job) labeler.reset();
    if (job_key != key) {
      // Loaded into locals and kept only when all of it loaded: a throw
      // leaves no mix of two jobs' robot, library and expert.
      CheckJobExpertUnchanged(spec);
      auto robot = RobotModel::Load(spec.robot_spec());
      auto library = MotionLibrary::Open(spec.motions());
      JobExpert expert = LoadJobExpert(spec.expert(), *robot);
      job_key.clear();
      job_robot = std::move(robot);
      job_library = std::move(library);
      job_expert = std::move(expert);
      job_key = key;
      GetLogger("labeler")->info("{}: job {}: {} motions in {}, expert {}", identity.id(), job, job_library->size(),
                                 spec.motions(), spec.expert());
    }
    if (motion < 0 || motion >= static_cast<int>(job_library->size())) {
      ThrowError("motion index {} outside {} ({} clips)", motion, spec.motions(), job_library->size());
    }
    if (same_job) {
      labeler_motion = -1;  // until the swap succeeds
      labeler->ReplaceMotions(job_library->LoadSet({motion}));
      labeler_motion = motion;
      return *labeler;
    }
    LabelerOptions lo;
    lo.num_threads = options.num_threads;
    lo.stop_requested = [this] { return Revoked(current_lease.load()); };
    labeler = std::make_unique<WindowLabeler>(job_expert.env_config, job_robot, job_library->LoadSet({motion}),
                                              job_expert.policy, SearchSettingsOf(spec), lo);
    labeler_key = key;
    labeler_motion = motion;
    return *labeler;
  }

  bool Revoked(int64_t lease_id) {
    std::lock_guard<std::mutex> lock(revoked_mu);
    return revoked.count(lease_id) > 0;
  }

  // Takes what has arrived on the grant and revocation topics without
  // waiting. Every worker's reader sees every worker's grants (keyed by
  // worker id); the topics are keep-last per worker, so a reader left
  // undrained only loses old samples, but revocations must be heard while
  // labeling. Our own late grant (of a request that timed out) is kept for
  // the next Step, and renewed meanwhile: its tasks are leased to us.
  void DrainControl() {
    transport::Sample s;
    while (grants->Take(&s, 0.0)) {
      LeaseGrant g;
      if (g.ParseFromString(s.payload) && g.worker_id() == identity.id() && g.leases_size() > 0) {
        std::lock_guard<std::mutex> lock(revoked_mu);
        late_grants.push_back(std::move(g));
      }
    }
    while (revocations->Take(&s, 0.0)) {
      LeaseRevocation r;
      if (!r.ParseFromString(s.payload) || r.worker_id() != identity.id()) continue;
      if (ignore_revocations) continue;
      std::lock_guard<std::mutex> lock(revoked_mu);
      for (int64_t id : r.lease_ids()) revoked.insert(id);
      GetLogger("labeler")->info("{}: {} lease(s) revoked: {}", identity.id(), r.lease_ids_size(), r.reason());
    }
  }

  // The lease ids of the late grants waiting for a Step, less revoked ones.
  std::vector<int64_t> LateGrantLeaseIds() {
    std::lock_guard<std::mutex> lock(revoked_mu);
    std::vector<int64_t> ids;
    for (const auto& g : late_grants) {
      for (const auto& l : g.leases()) {
        if (!revoked.count(l.lease_id())) ids.push_back(l.lease_id());
      }
    }
    return ids;
  }

  std::optional<LeaseGrant> TakeLateGrant() {
    std::lock_guard<std::mutex> lock(revoked_mu);
    if (late_grants.empty()) return std::nullopt;
    LeaseGrant g = std::move(late_grants.front());
    late_grants.erase(late_grants.begin());
    return g;
  }

  std::optional<LeaseGrant> RequestLease() {
    DrainControl();
    if (auto late = TakeLateGrant()) return late;
    LeaseRequest req;
    req.set_worker_id(identity.id());
    req.set_max_tasks(std::max(1, options.tasks_per_lease));
    req.set_request_id(++request_id);
    if (requests->matched_readers() == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));  // no coordinator (yet)
      return std::nullopt;
    }
    const auto t0 = Clock::now();
    requests->Write(identity.id(), req.SerializeAsString());
    const auto deadline = Clock::now() + std::chrono::duration<double>(options.request_timeout_s);
    transport::Sample s;
    while (Clock::now() < deadline) {
      if (!grants->Take(&s, 0.05)) continue;
      LeaseGrant g;
      // Grants are keyed by worker id; other workers' grants are skipped. A
      // late grant of an earlier request is still ours: take it (its tasks
      // would otherwise sit leased until they expire).
      if (!g.ParseFromString(s.payload) || g.worker_id() != identity.id()) continue;
      if (g.leases_size() > 0) {
        // Only requests answered with work count: idle polls are not a
        // job's cost.
        ++counters.lease_requests;
        counters.lease_wait_seconds += std::chrono::duration<double>(Clock::now() - t0).count();
      }
      return g;
    }
    return std::nullopt;
  }

  bool Step() {
    // Between grants only (no lease or renewer thread is live here): a
    // coordinator unmatched for --hub-lost-exit-s ends Run with HubLost.
    hubs.Check("labeler coordinator", requests->matched_readers());
    Beat(consecutive_errors > 0 ? "backing off" : "idle");
    if (const auto now = Clock::now(); now < backoff_until) {
      // After errors: wait (in slices, so Run sees its stop flag) before
      // asking for more work; revocations and grants are still drained,
      // and a late grant (leased to us already) ends the wait.
      DrainControl();
      if (LateGrantLeaseIds().empty()) {
        std::this_thread::sleep_for(std::min<Clock::duration>(backoff_until - now, std::chrono::milliseconds(200)));
        return false;
      }
    }
    {
      // Revocations of leases we no longer hold or wait for are done with
      // (lease ids are never reused): keep only those of pending late grants.
      std::lock_guard<std::mutex> lock(revoked_mu);
      std::set<int64_t> keep;
      for (const auto& g : late_grants) {
        for (const auto& l : g.leases()) {
          if (revoked.count(l.lease_id())) keep.insert(l.lease_id());
        }
      }
      revoked.swap(keep);
    }
    const auto grant = RequestLease();
    if (!grant || grant->leases_size() == 0) return false;
    const double lease_s = grant->lease_s() > 0 ? grant->lease_s() : 30.0;
    // Renew every lease of the grant (every third of the lease) until each
    // is reported, and take revocations and others' grants meanwhile.
    std::mutex mu;
    std::condition_variable cv;
    bool done = false;
    std::vector<int64_t> pending;
    for (const auto& lease : grant->leases()) pending.push_back(lease.lease_id());
    std::thread renewer([&] {
      std::unique_lock<std::mutex> lock(mu);
      auto next_renewal = Clock::now() + std::chrono::duration<double>(lease_s / 3);
      while (!cv.wait_for(lock, std::chrono::milliseconds(100), [&] { return done; })) {
        DrainControl();
        if (Clock::now() < next_renewal) continue;
        next_renewal = Clock::now() + std::chrono::duration<double>(lease_s / 3);
        LeaseRenewal renewal;
        renewal.set_worker_id(identity.id());
        for (int64_t id : pending) {
          if (!Revoked(id)) renewal.add_lease_ids(id);
        }
        // Our late grants (arrived while labeling) wait for the next Step:
        // renew them too, or they expire before we start them.
        for (int64_t id : LateGrantLeaseIds()) renewal.add_lease_ids(id);
        if (renewal.lease_ids_size() > 0) renewals->Write(identity.id(), renewal.SerializeAsString());
      }
    });
    for (const auto& lease : grant->leases()) {
      if (Revoked(lease.lease_id())) {
        ++counters.revoked;
        GetLogger("labeler")->info("{}: task {} of {} revoked before it started; skipped", identity.id(),
                                   lease.task().task_index(), lease.job_id());
        std::lock_guard<std::mutex> lock(mu);
        pending.erase(std::remove(pending.begin(), pending.end(), lease.lease_id()), pending.end());
        continue;
      }
      current_lease = lease.lease_id();
      TaskResult r;
      r.set_job_id(lease.job_id());
      r.set_task_index(lease.task().task_index());
      r.set_lease_id(lease.lease_id());
      r.set_worker_id(identity.id());
      const auto t0 = Clock::now();
      try {
        const int motion = lease.task().motion_index();
        auto& wl = LabelerFor(lease.job_id(), lease.spec(), motion);
        if (wl.motion_name(0) != lease.task().motion_name()) {
          ThrowError("task {}: motion {} of {} is '{}', the task names '{}'", lease.task().task_index(), motion,
                     lease.spec().motions(), wl.motion_name(0), lease.task().motion_name());
        }
        Beat("labeling");
        const WindowResult w = wl.Label(0, lease.task().window());
        const double top = wl.settings().grid_kg.empty() ? 0.0 : wl.settings().grid_kg.front();
        r.set_cap_kg(!wrong_labels ? w.cap_kg : (w.cap_kg == top ? 0.0 : top));
        r.set_rollouts(w.rollouts);
        r.set_rollouts_simulated(w.rollouts_simulated);
        r.set_steps_simulated(w.steps_simulated);
        counters.rollouts += w.rollouts;
        counters.steps_simulated += w.steps_simulated;
      } catch (const LabelStopped& e) {
        // Revoked mid-window: nobody wants this result any more.
        ++counters.revoked;
        current_lease = 0;
        GetLogger("labeler")->info("{}: task {} of {} revoked: {}", identity.id(), lease.task().task_index(),
                                   lease.job_id(), e.what());
        std::lock_guard<std::mutex> lock(mu);
        pending.erase(std::remove(pending.begin(), pending.end(), lease.lease_id()), pending.end());
        continue;
      } catch (const std::exception& e) {
        // heft::Error or anything else: report it, keep serving.
        r.set_error(e.what());
        ++counters.errors;
        labeler.reset();  // rebuild the job's labeler next time
        GetLogger("labeler")->error("{}: {}", identity.id(), e.what());
      }
      current_lease = 0;
      r.set_seconds(std::chrono::duration<double>(Clock::now() - t0).count());
      counters.label_seconds += r.seconds();
      const auto send_start = Clock::now();
      // A volatile write with no coordinator matched would be lost: wait
      // (bounded) for one. A result lost anyway only costs a re-label when
      // the lease expires.
      for (int i = 0; i < 200 && results->matched_readers() == 0; ++i) {
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      bool sent = false;
      for (int attempt = 0; attempt < 5 && !(sent = results->Write(identity.id(), r.SerializeAsString())); ++attempt) {
      }
      counters.send_seconds += std::chrono::duration<double>(Clock::now() - send_start).count();
      if (sent && r.error().empty()) ++counters.windows;
      consecutive_errors = r.error().empty() ? 0 : consecutive_errors + 1;
      std::lock_guard<std::mutex> lock(mu);
      pending.erase(std::remove(pending.begin(), pending.end(), lease.lease_id()), pending.end());
    }
    {
      std::lock_guard<std::mutex> lock(mu);
      done = true;
    }
    cv.notify_all();
    renewer.join();
    {
      // Lease ids are never reused: the ones of this grant are done with.
      std::lock_guard<std::mutex> lock(revoked_mu);
      for (const auto& lease : grant->leases()) revoked.erase(lease.lease_id());
    }
    // Errors in a row (a labeled window resets the count): back off,
    // doubling per error, before asking for more work.
    if (consecutive_errors > 0) {
      const double wait_s = std::min(options.max_error_backoff_s,
                                     options.error_backoff_s * std::ldexp(1.0, std::min(consecutive_errors - 1, 30)));
      backoff_until = Clock::now() + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(wait_s));
      GetLogger("labeler")->warn("{}: {} error(s) in a row: waiting {} s before asking for more work",
                                 identity.id(), consecutive_errors, wait_s);
    }
    return true;
  }

  void Beat(const std::string& state) {
    const auto now = Clock::now();
    if (std::chrono::duration<double>(now - last_beat).count() < options.heartbeat_period_s) return;
    last_beat = now;
    auto h = identity.NewHeartbeat(state);
    h.set_chunks(counters.windows);
    h.set_frames(counters.steps_simulated);
    h.set_message(fmt::format("windows {}; errors {}; revoked {}", counters.windows, counters.errors, counters.revoked));
    status->Write(identity.id(), h.SerializeAsString());
  }

  transport::Bus& bus;
  cluster::ServiceIdentity identity;
  FarmWorkerOptions options;
  std::unique_ptr<transport::Writer> requests, renewals, results, status;
  std::unique_ptr<transport::Reader> grants, revocations;
  // Guards revoked and late_grants (the renewer thread fills them).
  std::mutex revoked_mu;
  std::set<int64_t> revoked;
  std::vector<LeaseGrant> late_grants;
  std::atomic<int64_t> current_lease{0};
  bool ignore_revocations = false;
  bool wrong_labels = false;  // HEFT_FAULT_WRONG_LABELS
  uint64_t request_id = 0;
  std::unique_ptr<WindowLabeler> labeler;
  std::string labeler_key;  // job id + '\0' + serialized spec
  int labeler_motion = -1;
  std::string job_key;  // of job_robot, job_library, job_expert
  std::shared_ptr<const RobotModel> job_robot;
  std::shared_ptr<const MotionLibrary> job_library;
  JobExpert job_expert;
  FarmWorkerCounters counters;
  Clock::time_point last_beat;
  cluster::HubWatch hubs{identity.id(), options.hub_lost_exit_s, "--hub-lost-exit-s"};
  int consecutive_errors = 0;       // tasks in a row that ended in an error
  Clock::time_point backoff_until;  // no lease requests before this
};

FarmWorker::FarmWorker(transport::Bus& bus, const std::string& id, const FarmWorkerOptions& options)
    : impl_(std::make_unique<Impl>(bus, id, options)) {}
FarmWorker::~FarmWorker() = default;

bool FarmWorker::Step() { return impl_->Step(); }
const FarmWorkerCounters& FarmWorker::counters() const { return impl_->counters; }

void FarmWorker::Run(const std::atomic<bool>& stop) {
  GetLogger("labeler")->info("{}: labeler worker on {}", impl_->identity.id(), impl_->bus.Describe());
  while (!stop.load()) {
    if (!Step()) std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  const FarmWorkerCounters& c = impl_->counters;
  const double cpu_s = CpuSeconds();
  GetLogger("labeler")->info(
      "{}: stats: windows={} errors={} revoked={} lease_requests={} label_s={:.3f} load_s={:.3f} lease_wait_s={:.3f} "
      "send_s={:.3f} cpu_s={:.3f}",
      impl_->identity.id(), c.windows, c.errors, c.revoked, c.lease_requests, c.label_seconds, c.load_seconds,
      c.lease_wait_seconds, c.send_seconds, cpu_s);
}

}  // namespace heft::labeler
