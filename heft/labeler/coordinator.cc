#include "heft/labeler/coordinator.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <thread>

#include "fmt/format.h"
#include "heft/cluster.pb.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/labeler/farm_topics.h"
#include "heft/labeler/farm_worker.h"
#include "heft/transport/topics.h"
#include "heft/wpc/caps_file.h"
#include "heft/wpc/window_search.h"

namespace heft::labeler {

void CheckSubmitKey(const std::string& key, const std::string& field) {
  // The key as it may be echoed: printable, and cut short.
  auto shown = [&] {
    std::string out;
    for (size_t i = 0; i < key.size() && i < 40; ++i) {
      const unsigned char c = static_cast<unsigned char>(key[i]);
      out += c >= 0x20 && c < 0x7f ? std::string(1, key[i]) : fmt::format("\\x{:02x}", c);
    }
    return key.size() > 40 ? out + "..." : out;
  };
  if (key.empty() || key.size() > 128) {
    ThrowError("{}: '{}': expected 1 to 128 characters, got {}", field, shown(), key.size());
  }
  for (const char c : key) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '.' ||
                    c == '_' || c == ':' || c == '-';
    if (!ok) {
      ThrowError("{}: '{}': character {:#04x} is not one of [A-Za-z0-9._:-]", field, shown(),
                 static_cast<unsigned char>(c));
    }
  }
}

void ValidateSubmit(const ControlRequest& req) {
  if (req.tasks_size() == 0) ThrowError("submit: field tasks: empty: the job has no windows to label");
  if (req.has_submit_key()) CheckSubmitKey(req.submit_key(), "submit: field submit_key");
  const auto& spec = req.spec();
  if (spec.motions().empty() || spec.expert().empty() || spec.robot_spec().empty()) {
    ThrowError("submit: fields motions, expert and robot_spec must be set");
  }
  if (!BuiltinExpert(spec.expert()) && !spec.has_expert_crc64() && !spec.has_expert_crc32()) {
    ThrowError("submit: field expert_crc64: unset for checkpoint '{}' (workers check the checkpoint against it)",
               spec.expert());
  }
  const SearchSettings settings = SearchSettingsOf(spec);
  // The experts' envs step at 50 Hz (CheckedJobSpec checks the expert's own rate).
  try {
    ValidateSearchSettings(settings, kSubmitControlDtS);
  } catch (const Error& e) {
    ThrowError("submit: {}", e.what());
  }
  for (int i = 0; i < req.tasks_size(); ++i) {
    const auto& t = req.tasks(i);
    if (t.task_index() != i) {
      ThrowError("submit: tasks[{}]: task_index {} (tasks must be numbered 0, 1, ...)", i, t.task_index());
    }
    if (t.motion_name().empty()) ThrowError("submit: tasks[{}].motion_name: empty", i);
  }
}

Coordinator::Coordinator(transport::Bus& bus, const CoordinatorConfig& config, const std::string& id)
    : bus_(bus), config_(config), identity_(id, cluster::Heartbeat::LABELER_COORDINATOR) {
  if (!(config.lease_s() > 0) || !std::isfinite(config.lease_s())) {
    ThrowError("coordinator: field lease_s: value {}: expected > 0 and finite", config.lease_s());
  }
  if (config.max_attempts() < 1) {
    ThrowError("coordinator: field max_attempts: value {}: expected >= 1", config.max_attempts());
  }
  store_ = JobStore::Open(config.db());
  control_ = bus.CreateReader(kControlTopic, FarmQos());
  lease_requests_ = bus.CreateReader(kLeaseRequestTopic, FarmQos());
  renewals_ = bus.CreateReader(kLeaseRenewalTopic, FarmQos());
  results_ = bus.CreateReader(kResultTopic, FarmQos());
  replies_ = bus.CreateWriter(kControlReplyTopic, FarmQos());
  grants_ = bus.CreateWriter(kLeaseGrantTopic, FarmWorkerQos());
  revocations_ = bus.CreateWriter(kLeaseRevocationTopic, FarmWorkerQos());
  status_ = bus.CreateWriter(transport::kStatusTopic, transport::StatusQos());
  int unfinished = 0;
  const auto jobs = store_->ListJobs();
  for (const auto& j : jobs) unfinished += j.state == JobState::kQueued || j.state == JobState::kRunning;
  GetLogger("labeler")->info("{}: store {} ({} jobs, {} unfinished); lease {} s, {} attempts per task; bus {}", id,
                             config.db(), jobs.size(), unfinished, config.lease_s(),
                             config.max_attempts(), bus.Describe());
}

Coordinator::~Coordinator() = default;

int Coordinator::Poll(double timeout_s) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  int handled = 0;
  while (true) {
    transport::Sample s;
    int round = 0;
    // Results first (they finish work), then renewals, leases, the CLI.
    while (round < 64 && results_->Take(&s, 0.0)) HandleResult(s.payload), ++round;
    while (round < 128 && renewals_->Take(&s, 0.0)) HandleRenewal(s.payload), ++round;
    while (round < 192 && lease_requests_->Take(&s, 0.0)) HandleLeaseRequest(s.payload), ++round;
    while (round < 256 && control_->Take(&s, 0.0)) HandleControl(s.payload), ++round;
    handled += round;
    const double now = JobStore::NowS();
    if (now - last_expire_ >= 0.5) {
      last_expire_ = now;
      const int expired = store_->ExpireLeases(now, config_.max_attempts());
      if (expired > 0) GetLogger("labeler")->info("{}: {} expired leases back in the queue", identity_.id(), expired);
    }
    if (now - last_beat_ >= config_.heartbeat_period_s()) {
      last_beat_ = now;
      auto h = identity_.NewHeartbeat("serving");
      int64_t done = 0, total = 0, failed = 0;
      for (const auto& j : store_->ListJobs()) {
        if (j.state == JobState::kCancelled) continue;
        done += j.done;
        total += j.total;
        failed += j.failed;
      }
      h.set_chunks(results_accepted_);
      h.set_message(fmt::format("windows {}/{}; failed {}; duplicate results {}; bad messages {}", done, total,
                                failed, results_duplicate_, bad_messages_));
      status_->Write(identity_.id(), h.SerializeAsString());
    }
    if (round > 0 || std::chrono::steady_clock::now() >= deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  return handled;
}

void Coordinator::Run(const std::atomic<bool>& stop) {
  while (!stop.load()) {
    try {
      Poll(0.1);
    } catch (const std::exception& e) {
      // e.g. SQLite busy past its timeout (an operator's shell holding a lock): log, keep serving.
      GetLogger("labeler")->error("{}: {}", identity_.id(), e.what());
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }
}

JobStatus Coordinator::StatusOf(const JobInfo& j) const {
  JobStatus s;
  s.set_job_id(j.id);
  s.set_state(JobStateName(j.state));
  s.set_total(j.total);
  s.set_done(j.done);
  s.set_leased(j.leased);
  s.set_queued(j.queued);
  s.set_duplicates(j.duplicates);
  s.set_created_s(j.created_s);
  s.set_finished_s(j.finished_s);
  s.set_failed(j.failed);
  s.mutable_spec()->ParseFromString(j.spec);
  if (j.failed > 0) {
    const auto failures = store_->Failures(j.id);
    for (size_t i = 0; i < failures.size() && i < 5; ++i) {
      const auto& f = failures[i];
      s.add_failures(fmt::format("{} window {}: {}", f.motion_name, f.window, f.error));
    }
  }
  // Rate over the last minute of results (SQL aggregates: a status of a
  // 100k-window job reads no rows).
  const double now = JobStore::NowS();
  const ResultStats stats = store_->Stats(j.id, now - 60.0);
  const bool finished = j.state == JobState::kDone || j.state == JobState::kFailed;
  if (finished) {
    s.set_windows_per_second(stats.results / std::max(1e-3, j.finished_s - j.created_s));
  } else if (stats.recent > 1) {
    s.set_windows_per_second(stats.recent / std::max(now - stats.first_recent_s, 1e-3));
  }
  s.set_rollouts(stats.rollouts);
  return s;
}

config::PayloadCapsFile CapsFileOf(const JobStore& store, const std::string& job_id) {
  const JobInfo j = store.GetJob(job_id);
  if (j.state == JobState::kFailed) {
    std::string list;
    const auto failures = store.Failures(job_id);
    for (size_t i = 0; i < failures.size() && i < 5; ++i) {
      list += fmt::format("; {} window {}: {}", failures[i].motion_name, failures[i].window, failures[i].error);
    }
    ThrowError("job {}: failed: {} of {} windows could not be labeled{}{}", job_id, j.failed, j.total, list,
               failures.size() > 5 ? "; ..." : "");
  }
  if (j.state != JobState::kDone) {
    ThrowError("job {}: not done ({} of {} windows labeled, state {})", job_id, j.done, j.total, JobStateName(j.state));
  }
  LabelJobSpec spec;
  spec.ParseFromString(j.spec);
  config::PayloadCapsFile f = MakeCapsFileHeader(SearchSettingsOf(spec), spec.robot(), spec.expert());
  if (spec.has_expert_crc64()) f.set_expert_crc64(spec.expert_crc64());
  if (spec.has_expert_crc32()) f.set_expert_crc32(spec.expert_crc32());
  f.set_motion_library(spec.motions());
  // Motions in index order, windows in order.
  std::map<int, std::pair<std::string, std::map<int, double>>> motions;
  for (const auto& r : store.Results(job_id)) {
    auto& m = motions[r.motion_index];
    m.first = r.motion_name;
    m.second[r.window] = r.cap_kg;
  }
  for (const auto& [index, m] : motions) {
    auto* mc = f.add_motions();
    mc->set_motion(m.first);
    int expect = 0;
    for (const auto& [window, cap] : m.second) {
      if (window != expect++) ThrowError("job {}: motion {}: window {} has no result", job_id, m.first, expect - 1);
      mc->add_cap_kg(cap);
    }
  }
  return f;
}

ControlReply Coordinator::Results(const std::string& job_id) const {
  ControlReply r;
  r.set_job_id(job_id);
  r.set_caps_file(CapsFileOf(*store_, job_id).SerializeAsString());
  return r;
}

void Coordinator::HandleControl(const std::string& payload) {
  auto log = GetLogger("labeler");
  ControlRequest req;
  ControlReply reply;
  if (!req.ParseFromString(payload) || req.requester().empty()) {
    BadMessage(kControlTopic, payload.size());
    return;
  }
  // A repeated request (the CLI resends until it hears back) gets the
  // reply it already got: a resent SUBMIT makes no second job.
  const auto key = std::make_pair(req.requester(), req.request_id());
  if (const auto it = reply_cache_.find(key); it != reply_cache_.end()) {
    replies_->Write(req.requester(), it->second);
    return;
  }
  try {
    switch (req.op()) {
      case ControlRequest::SUBMIT: {
        // The CLI checked the job (CheckedJobSpec); a message from anywhere
        // else is checked here too, as far as it can be without the files.
        ValidateSubmit(req);
        std::vector<TaskSpec> tasks;
        for (const auto& t : req.tasks()) tasks.push_back(TaskSpec{t.motion_index(), t.motion_name(), t.window()});
        bool existing = false;
        const std::string id =
            store_->CreateJob(req.spec().SerializeAsString(), tasks, JobStore::NowS(), req.submit_key(), &existing);
        reply.set_job_id(id);
        reply.set_existing_job(existing);
        if (existing) {
          // Its state, so the CLI can say a key's job is over.
          *reply.add_jobs() = StatusOf(store_->GetJob(id));
          log->info("{}: job {} again for submit key '{}' (a retried submit): no new job", identity_.id(), id,
                    req.submit_key());
        } else {
          log->info("{}: job {}: {} windows of {} (expert {}, grid {}, {})", identity_.id(), id, tasks.size(),
                    req.spec().motions(), req.spec().expert(), req.spec().load_grid(), req.spec().method());
        }
        break;
      }
      case ControlRequest::STATUS:
        if (req.job_id().empty()) {
          for (const auto& j : store_->ListJobs()) *reply.add_jobs() = StatusOf(j);
        } else {
          *reply.add_jobs() = StatusOf(store_->GetJob(req.job_id()));
        }
        break;
      case ControlRequest::RESULTS:
        reply = Results(req.job_id());
        break;
      case ControlRequest::CANCEL: {
        const auto ended = store_->CancelJob(req.job_id());
        *reply.add_jobs() = StatusOf(store_->GetJob(req.job_id()));
        // Tell the workers now rather than at their next renewal.
        std::map<std::string, std::vector<int64_t>> by_worker;
        for (const auto& e : ended) by_worker[e.worker].push_back(e.lease_id);
        for (const auto& [worker, ids] : by_worker) Revoke(worker, ids, "job " + req.job_id() + " cancelled");
        log->info("{}: job {} cancelled ({} leases revoked)", identity_.id(), req.job_id(), ended.size());
        break;
      }
      default:
        ThrowError("field op: {}: unknown", static_cast<int>(req.op()));
    }
  } catch (const std::exception& e) {
    reply.set_error(e.what());
  }
  reply.set_requester(req.requester());
  reply.set_request_id(req.request_id());
  const std::string bytes = reply.SerializeAsString();
  replies_->Write(req.requester(), bytes);
  // Keep the last replies (not RESULTS: they are large and read-only, so a
  // repeat may just be answered again).
  if (req.op() != ControlRequest::RESULTS) {
    reply_cache_[key] = bytes;
    reply_order_.push_back(key);
    while (reply_order_.size() > 256) {
      reply_cache_.erase(reply_order_.front());
      reply_order_.pop_front();
    }
  }
}

void Coordinator::HandleLeaseRequest(const std::string& payload) {
  LeaseRequest req;
  if (!req.ParseFromString(payload) || req.worker_id().empty()) {
    BadMessage(kLeaseRequestTopic, payload.size());
    return;
  }
  LeaseGrant grant;
  grant.set_worker_id(req.worker_id());
  grant.set_request_id(req.request_id());
  grant.set_lease_s(config_.lease_s());
  try {
    const auto leases =
        store_->LeaseTasks(req.worker_id(), std::clamp(req.max_tasks(), 1, 16), config_.lease_s(), JobStore::NowS());
    for (const auto& l : leases) {
      auto* t = grant.add_leases();
      t->set_job_id(l.job_id);
      t->mutable_task()->set_task_index(l.task_index);
      t->mutable_task()->set_motion_index(l.motion_index);
      t->mutable_task()->set_motion_name(l.motion_name);
      t->mutable_task()->set_window(l.window);
      t->set_lease_id(l.lease_id);
      t->set_expires_s(l.expires_s);
      *t->mutable_spec() = SpecOf(l.job_id);
    }
  } catch (const std::exception& e) {
    GetLogger("labeler")->warn("{}: lease request from {}: {}", identity_.id(), req.worker_id(), e.what());
  }
  grants_->Write(req.worker_id(), grant.SerializeAsString());
}

void Coordinator::HandleRenewal(const std::string& payload) {
  LeaseRenewal r;
  if (!r.ParseFromString(payload) || r.worker_id().empty()) {
    BadMessage(kLeaseRenewalTopic, payload.size());
    return;
  }
  try {
    const auto lost = store_->RenewLeases(
        r.worker_id(), std::vector<int64_t>(r.lease_ids().begin(), r.lease_ids().end()), config_.lease_s(),
        JobStore::NowS());
    if (!lost.empty()) Revoke(r.worker_id(), lost, "lease expired, finished, cancelled or taken over");
  } catch (const std::exception& e) {
    GetLogger("labeler")->warn("{}: renewal from {}: {}", identity_.id(), r.worker_id(), e.what());
  }
}

void Coordinator::HandleResult(const std::string& payload) {
  auto log = GetLogger("labeler");
  TaskResult r;
  if (!r.ParseFromString(payload) || r.worker_id().empty()) {
    BadMessage(kResultTopic, payload.size());
    return;
  }
  try {
    if (!r.error().empty()) {
      const auto outcome = store_->RecordFailure(r.job_id(), r.task_index(), r.lease_id(), r.worker_id(), r.error(),
                                                 config_.max_attempts(), JobStore::NowS());
      log->warn("{}: {} could not label task {} of {}: {} ({})", identity_.id(), r.worker_id(), r.task_index(),
                r.job_id(), r.error(),
                outcome == FailureOutcome::kFailed     ? "last attempt: the task failed"
                : outcome == FailureOutcome::kRequeued ? "back in the queue"
                                                       : "a stale lease: ignored");
      return;
    }
    // A cap must be a load of the job's grid (or 0): a first result stands
    // for good, so a bad one must not get in.
    {
      const auto& grid = GridOf(r.job_id());
      if (r.cap_kg() != 0 && std::find(grid.begin(), grid.end(), r.cap_kg()) == grid.end()) {
        ThrowError("field cap_kg: {} is not a load of job {}'s grid {}", r.cap_kg(), r.job_id(), FormatLoadGrid(grid));
      }
    }
    const auto outcome = store_->RecordResult(r.job_id(), r.task_index(), r.lease_id(), r.worker_id(), r.cap_kg(),
                                              r.rollouts(), JobStore::NowS());
    if (outcome == ResultOutcome::kAccepted) {
      ++results_accepted_;
      const auto j = store_->GetJob(r.job_id());
      if (j.state == JobState::kDone) log->info("{}: job {} done ({} windows)", identity_.id(), j.id, j.total);
    } else if (outcome == ResultOutcome::kDuplicate) {
      ++results_duplicate_;
      log->info("{}: duplicate result for task {} of {} from {} (the first stands)", identity_.id(), r.task_index(),
                r.job_id(), r.worker_id());
    } else if (outcome == ResultOutcome::kNotLeased) {
      ++bad_messages_;
      log->warn("{}: result for task {} of {} from {} on lease {}, which was never its: rejected", identity_.id(),
                r.task_index(), r.job_id(), r.worker_id(), r.lease_id());
    } else {
      ++bad_messages_;
      log->warn("{}: result for unknown task {} of {} from {}", identity_.id(), r.task_index(), r.job_id(),
                r.worker_id());
    }
  } catch (const std::exception& e) {
    ++bad_messages_;
    log->warn("{}: result from {} rejected: {}", identity_.id(), r.worker_id(), e.what());
  }
}

void Coordinator::BadMessage(const char* topic, size_t bytes) {
  // Logged, but not without bound: a broken peer may send thousands.
  if (++bad_messages_ <= 20 || bad_messages_ % 1000 == 0) {
    GetLogger("labeler")->warn("{}: a message on {} that does not parse or names no sender ({} bytes); ignored "
                               "({} bad messages so far)",
                               identity_.id(), topic, bytes, bad_messages_);
  }
}

const LabelJobSpec& Coordinator::SpecOf(const std::string& job_id) {
  auto it = specs_.find(job_id);
  if (it == specs_.end()) {
    LabelJobSpec spec;
    spec.ParseFromString(store_->GetJob(job_id).spec);  // throws on an unknown job
    it = specs_.emplace(job_id, std::move(spec)).first;
  }
  return it->second;
}

const std::vector<double>& Coordinator::GridOf(const std::string& job_id) {
  auto it = grids_.find(job_id);
  if (it == grids_.end()) it = grids_.emplace(job_id, ParseLoadGrid(SpecOf(job_id).load_grid())).first;
  return it->second;
}

void Coordinator::Revoke(const std::string& worker, const std::vector<int64_t>& lease_ids, const std::string& reason) {
  LeaseRevocation r;
  r.set_worker_id(worker);
  for (int64_t id : lease_ids) r.add_lease_ids(id);
  r.set_reason(reason);
  revocations_->Write(worker, r.SerializeAsString());
}

}  // namespace heft::labeler
