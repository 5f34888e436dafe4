#include "heft/chaos/labeler_chaos.h"

#include <signal.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <map>
#include <memory>
#include <set>
#include <thread>

#include <fmt/format.h>

#include "heft/cluster/process.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/rng.h"
#include "heft/labeler/farm_client.h"
#include "heft/labeler/farm_topics.h"
#include "heft/labeler/farm_worker.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/procedural.h"
#include "heft/robot/robot_model.h"
#include "heft/transport/dds_bus.h"
#include "heft/wpc/expert.h"
#include "heft/wpc/window_search.h"

namespace heft::chaos {
namespace {

namespace fs = std::filesystem;
using cluster::ChildProcess;
using labeler::JobInfo;
using labeler::JobState;

constexpr const char* kIntruderId = "chaos-intruder";
constexpr const char* kExpert = "builtin:reference";
// Jobs cycle through these grids, so the labels differ between jobs.
const std::vector<std::string>& Grids() {
  static const std::vector<std::string> grids = {"30:0:5", "30:0:10", "30:0:15"};
  return grids;
}

double Since(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// One service of the farm: how to start it and what the soak did to it.
struct Service {
  std::string name;
  std::vector<std::string> argv;
  std::vector<std::string> env;
  std::string log;
  std::unique_ptr<ChildProcess> process;
  double down_until = -1;    // killed: restart then
  double paused_until = -1;  // stopped: SIGCONT then
  int fault = -1;            // the fault being held (index into the schedule)
};

// A submitted key and what the soak knows about it.
struct Submission {
  std::string key, grid, job;  // job empty until a reply came
  int preceding_fault = -1;
};

// A fault whose recovery is awaited: the farm must label another window
// (or, for a duplicated request, the retry must get its job back).
struct PendingRecovery {
  int fault = 0;
  double since = 0;
  int64_t windows_at = 0;
};

class LabelerSoak {
 public:
  explicit LabelerSoak(const LabelerChaosOptions& o) : o_(o) {}

  LabelerChaosReport Run() {
    Setup();
    start_ = std::chrono::steady_clock::now();
    const double duration = 60.0 * o_.minutes;
    size_t next_fault = 0;
    double next_poll = 0;
    while (true) {
      const double now = Since(start_);
      if (now < duration) {
        while (next_fault < schedule_.size() && schedule_[next_fault].at_s <= now) Inject(next_fault++, now);
      }
      Release(now, /*all=*/now >= duration);
      RetrySubmits();
      if (now >= next_poll) {
        Poll(now);
        next_poll = now + 0.5;
        if (now < duration) KeepJobsComing();
      }
      if (now >= duration) {
        if (AllSettled()) break;
        if (now > duration + o_.settle_timeout_s) {
          Broken(fmt::format("the jobs did not all finish within {:.0f} s after the last fault", o_.settle_timeout_s),
                 last_fault_);
          break;
        }
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    FinalChecks();
    for (auto& s : services_) {
      if (s.process && s.process->running()) s.process->Stop(10.0);
    }
    return report_;
  }

 private:
  void Setup() {
    if (o_.dir.empty()) ThrowError("heft chaos labeler: --dir is empty");
    if (o_.workers < 1) ThrowError("heft chaos labeler: --workers {}: expected >= 1", o_.workers);
    if (!(o_.minutes > 0)) ThrowError("heft chaos labeler: --minutes {}: expected > 0", o_.minutes);
    if (o_.clips < 1) ThrowError("heft chaos labeler: clips {}: expected >= 1", o_.clips);
    std::error_code ec;
    fs::create_directories(o_.dir + "/logs", ec);
    if (ec) ThrowError("heft chaos labeler: --dir {}: cannot create it: {}", o_.dir, ec.message());
    db_ = fs::absolute(o_.dir + "/jobs.db").string();
    if (fs::exists(db_)) ThrowError("heft chaos labeler: {} exists: give a fresh --dir", db_);
    transport::EnsureDdsConfig(SourcePath("configs/dds/loopback.xml"));

    // The jobs' library and, per grid, the in-process labels it must get.
    library_ = fs::absolute(o_.dir + "/library").string();
    auto robot = RobotModel::Load(SourcePath("configs/robots/g1.textproto"));
    {
      MotionLibraryWriter writer(library_, robot->name(), robot->joint_names(), robot->keypoint_names(), 50.0,
                                 /*overwrite=*/true);
      for (const auto& spec : ProceduralSpecs(o_.clips, 7)) writer.Add(GenerateMotion(*robot, spec), nullptr, "procedural");
      writer.Finish();
    }
    auto set = MotionLibrary::Open(library_)->LoadSet();
    for (const auto& grid : Grids()) {
      const labeler::LabelJobSpec spec = labeler::CheckedJobSpec(library_, kExpert, "g1", 5.0, grid, 1.0, "linear");
      specs_[grid] = spec;
      WindowLabeler labeler(labeler::BuiltinExpertEnvConfig("g1"), robot, set, std::make_shared<ReferencePoseExpert>(),
                            labeler::SearchSettingsOf(spec));
      references_[grid] = LabelAllInProcess(labeler, kExpert);
    }
    for (const auto& t : labeler::TasksOfLibrary(library_, 5.0)) tasks_.push_back(t);

    const std::string binary = cluster::ServiceBinary("labeler");
    const std::vector<std::string> base = {binary, "--domain", std::to_string(o_.domain), "--timeout", "20"};
    auto add = [&](const std::string& name, std::vector<std::string> args, std::vector<std::string> env) {
      Service s;
      s.name = name;
      s.env = std::move(env);
      s.argv = base;
      s.argv.insert(s.argv.end(), args.begin(), args.end());
      s.log = o_.dir + "/logs/" + name + ".log";
      services_.push_back(std::move(s));
    };
    // max-attempts: a pause longer than the lease expires it, and kills
    // lose leases; the soak's tasks must not run out of attempts.
    add("coordinator", {"coordinator", "--db", db_, "--lease", fmt::format("{}", o_.lease_s), "--max-attempts", "1000"},
        {});
    for (int w = 0; w < o_.workers; ++w) {
      add(fmt::format("worker-{}", w), {"worker", "--id", fmt::format("worker-{}", w)}, o_.worker_env);
    }
    for (auto& s : services_) Start(s);

    std::vector<std::string> names;
    for (const auto& s : services_) names.push_back(s.name);
    FaultScheduleOptions so;
    so.duration_s = 60.0 * o_.minutes;
    so.mean_interval_s = o_.mean_fault_interval_s;
    so.num_targets = static_cast<int>(services_.size());
    so.max_hold_s = std::max(so.min_hold_s, 2.0 * o_.lease_s);  // pauses outlast a lease
    schedule_ = DrawFaultSchedule(o_.seed, so);
    fault_wall_s_.assign(schedule_.size(), 0.0);
    target_names_ = names;

    bus_ = transport::MakeDdsBus(o_.domain);
    client_ = std::make_unique<labeler::FarmClient>(*bus_, "chaos-client");
    rng_.Seed(o_.seed, 0x5B17);
  }

  void Start(Service& s) { s.process = std::make_unique<ChildProcess>(ChildProcess::Spawn(s.argv, s.log, s.env)); }

  std::string Fault(int index) const {
    return index < 0 ? "no fault yet" : DescribeFault(schedule_[index], target_names_);
  }
  void Broken(const std::string& what, int fault) {
    report_.broken.push_back(fmt::format("{} (preceded by: {})", what, Fault(fault)));
  }

  void Inject(size_t index, double now) {
    const ScheduledFault& f = schedule_[index];
    const int i = static_cast<int>(index);
    Service& s = services_[f.target];
    switch (f.kind) {
      case FaultKind::kKill:
        if (s.down_until >= 0) return;  // already down: nothing to kill
        s.process->Signal(SIGKILL);
        s.process->Wait(10.0);
        s.paused_until = -1;
        s.down_until = now + f.hold_s;
        s.fault = i;
        break;
      case FaultKind::kPause:
        if (s.down_until >= 0 || s.paused_until >= 0) return;
        s.process->Signal(SIGSTOP);
        s.paused_until = now + f.hold_s;
        s.fault = i;
        break;
      case FaultKind::kDuplicateRequest: {
        std::vector<int> known;
        for (int k = 0; k < static_cast<int>(submissions_.size()); ++k) {
          if (!submissions_[k].job.empty()) known.push_back(k);
        }
        if (known.empty()) return;
        duplicates_.push_back({known[rng_.UniformInt(known.size())], i, now});
        break;
      }
      case FaultKind::kIntruder:
        Intrude();
        pending_.push_back({i, now, windows_});
        break;
    }
    ++report_.faults[static_cast<int>(f.kind)].injected;
    last_fault_ = i;
    fault_wall_s_[index] = labeler::JobStore::NowS();
  }

  // Restarts what is due (or everything, once the faults are over) and
  // resumes what is paused.
  void Release(double now, bool all) {
    for (auto& s : services_) {
      if (s.paused_until >= 0 && (all || now >= s.paused_until)) {
        s.process->Signal(SIGCONT);
        s.paused_until = -1;
        pending_.push_back({s.fault, now, windows_});
      }
      if (s.down_until >= 0 && (all || now >= s.down_until)) {
        if (&s == &services_[0]) CheckStore("after a kill of the coordinator", s.fault);
        Start(s);
        s.down_until = -1;
        pending_.push_back({s.fault, now, windows_});
      }
      if (s.down_until < 0 && s.paused_until < 0 && !s.process->running()) {
        Broken(fmt::format("{} exited by itself ({}); see {}", s.name, s.process->Describe(), s.log), last_fault_);
        Start(s);
      }
    }
  }

  void CheckStore(const std::string& when, int fault) {
    try {
      labeler::JobStore::Open(db_)->CheckIntegrity();
    } catch (const Error& e) {
      Broken(fmt::format("the job store fails its integrity check {}: {}", when, e.what()), fault);
    }
    ++report_.integrity_checks;
  }

  // A SUBMIT of submission k (a new key, a retry after no reply, or a
  // duplicate); returns the job id, or "" if no reply came.
  std::string Submit(const Submission& sub) {
    labeler::ControlRequest req;
    req.set_op(labeler::ControlRequest::SUBMIT);
    *req.mutable_spec() = specs_.at(sub.grid);
    for (const auto& t : tasks_) *req.add_tasks() = t;
    req.set_submit_key(sub.key);
    try {
      const auto reply = client_->Call(req, 2.0);
      return reply.job_id();
    } catch (const Error&) {
      return "";  // the coordinator is down or paused: retried
    }
  }

  void RetrySubmits() {
    for (auto& sub : submissions_) {
      if (!sub.job.empty()) continue;
      sub.job = Submit(sub);
      if (!sub.job.empty()) job_grid_[sub.job] = sub.grid;
    }
    for (size_t d = 0; d < duplicates_.size();) {
      Duplicate& dup = duplicates_[d];
      const Submission& sub = submissions_[dup.submission];
      const std::string job = Submit(sub);
      if (job.empty()) {
        ++d;
        continue;
      }
      if (job != sub.job) {
        Broken(fmt::format("submit key '{}' made {} and, sent again, {}", sub.key, sub.job, job), dup.fault);
      }
      Recovered(dup.fault, Since(start_) - dup.since);
      duplicates_.erase(duplicates_.begin() + static_cast<long>(d));
    }
  }

  // Keeps two jobs unfinished while faults are injected.
  void KeepJobsComing() {
    int open = 0;
    for (const auto& sub : submissions_) {
      if (sub.job.empty()) {
        ++open;
        continue;
      }
      const auto it = jobs_.find(sub.job);
      if (it == jobs_.end() || (it->second.state != JobState::kDone && it->second.state != JobState::kFailed)) ++open;
    }
    while (open < 2) {
      Submission sub;
      sub.key = fmt::format("chaos-{}-{}", o_.seed, submissions_.size());
      sub.grid = Grids()[submissions_.size() % Grids().size()];
      sub.preceding_fault = last_fault_;
      submissions_.push_back(sub);
      ++open;
    }
  }

  void Poll(double now) {
    try {
      if (!store_) store_ = labeler::JobStore::Open(db_);
      int64_t windows = 0;
      jobs_.clear();
      for (const auto& job : store_->ListJobs()) {
        jobs_[job.id] = job;
        windows += job.done;
        if (job.state == JobState::kFailed && failed_reported_.insert(job.id).second) {
          Broken(fmt::format("{} failed ({} of {} windows failed)", job.id, job.failed, job.total), last_fault_);
        }
      }
      if (windows > windows_) {
        windows_ = windows;
        for (size_t p = 0; p < pending_.size();) {
          if (windows_ > pending_[p].windows_at) {
            Recovered(pending_[p].fault, now - pending_[p].since);
            pending_.erase(pending_.begin() + static_cast<long>(p));
          } else {
            ++p;
          }
        }
      }
    } catch (const Error&) {
      store_.reset();  // the coordinator is creating or migrating it: next poll
    }
  }

  void Recovered(int fault, double seconds) {
    FaultTally& t = report_.faults[static_cast<int>(schedule_[fault].kind)];
    ++t.recovered;
    t.worst_recovery_s = std::max(t.worst_recovery_s, seconds);
  }

  bool AllSettled() {
    if (!duplicates_.empty()) return false;
    for (const auto& sub : submissions_) {
      if (sub.job.empty()) return false;
      const auto it = jobs_.find(sub.job);
      if (it == jobs_.end()) return false;
      if (it->second.state != JobState::kDone && it->second.state != JobState::kFailed) return false;
    }
    return !submissions_.empty();
  }

  // Junk on every farm topic, and well-formed lies: a result for a lease
  // nobody gave, a renewal of leases nobody holds, a greedy lease request.
  void Intrude() {
    if (!intruder_control_) {
      intruder_control_ = bus_->CreateWriter(labeler::kControlTopic, labeler::FarmQos());
      intruder_requests_ = bus_->CreateWriter(labeler::kLeaseRequestTopic, labeler::FarmQos());
      intruder_renewals_ = bus_->CreateWriter(labeler::kLeaseRenewalTopic, labeler::FarmQos());
      intruder_results_ = bus_->CreateWriter(labeler::kResultTopic, labeler::FarmQos());
    }
    const std::string junk = "\xff\xff\xff\xff chaos: not protobuf";
    for (auto* w : {intruder_control_.get(), intruder_requests_.get(), intruder_renewals_.get(),
                    intruder_results_.get()}) {
      w->Write(kIntruderId, junk);
    }
    for (const auto& sub : submissions_) {
      const auto job = jobs_.find(sub.job);
      if (job == jobs_.end() || job->second.state == JobState::kDone) continue;  // lies that could still land
      labeler::TaskResult r;
      r.set_job_id(sub.job);
      r.set_task_index(static_cast<int>(rng_.UniformInt(tasks_.size())));
      r.set_lease_id(static_cast<int64_t>(rng_.UniformInt(1000)) + 1);
      r.set_worker_id(kIntruderId);
      r.set_rollouts(1);
      r.set_cap_kg(30);  // on every grid (the top load)
      intruder_results_->Write(kIntruderId, r.SerializeAsString());
    }
    labeler::LeaseRenewal renewal;
    renewal.set_worker_id(kIntruderId);
    renewal.add_lease_ids(424242);
    intruder_renewals_->Write(kIntruderId, renewal.SerializeAsString());
    labeler::LeaseRequest greedy;
    greedy.set_worker_id(std::string(kIntruderId) + "-greedy");
    greedy.set_max_tasks(1000000);
    intruder_requests_->Write(kIntruderId, greedy.SerializeAsString());
  }

  void FinalChecks() {
    CheckStore("at the end", last_fault_);
    std::vector<JobInfo> stored;
    try {
      stored = labeler::JobStore::Open(db_)->ListJobs();
    } catch (const Error& e) {
      Broken(fmt::format("the job store cannot be read at the end: {}", e.what()), last_fault_);
      return;
    }
    std::set<std::string> made;
    for (const auto& sub : submissions_) {
      if (!sub.job.empty()) made.insert(sub.job);
    }
    if (stored.size() != submissions_.size() || made.size() != submissions_.size()) {
      Broken(fmt::format("{} submit keys made {} distinct jobs; the store holds {}", submissions_.size(), made.size(),
                         stored.size()),
             last_fault_);
    }
    auto store = labeler::JobStore::Open(db_);
    for (const auto& job : stored) {
      const auto grid = job_grid_.find(job.id);
      if (grid == job_grid_.end()) {
        Broken(fmt::format("{} is in the store but no submit key made it", job.id), last_fault_);
        continue;
      }
      const auto rows = store->Results(job.id);
      // A problem is blamed on the last fault before the job finished (its
      // store time), or the last fault of all if it did not.
      int blamed = last_fault_;
      if (job.finished_s > 0) {
        blamed = -1;
        for (int f = 0; f < static_cast<int>(fault_wall_s_.size()); ++f) {
          if (fault_wall_s_[f] > 0 && fault_wall_s_[f] <= job.finished_s) blamed = f;
        }
      }
      for (const auto& line : CheckJobResults(job, rows, references_.at(grid->second), kIntruderId)) {
        Broken(line, blamed);
      }
      ++report_.jobs;
      report_.windows += static_cast<int>(rows.size());
      report_.duplicates += job.duplicates;
    }
    // Faults whose recovery the end of the soak overtook count as
    // recovered when every job finished (nothing was left to label).
    if (report_.broken.empty()) {
      for (const auto& p : pending_) Recovered(p.fault, Since(start_) - p.since);
      pending_.clear();
    }
  }

  struct Duplicate {
    int submission;
    int fault;
    double since;
  };

  LabelerChaosOptions o_;
  std::string db_, library_;
  std::map<std::string, labeler::LabelJobSpec> specs_;
  std::map<std::string, config::PayloadCapsFile> references_;
  std::vector<labeler::TaskRef> tasks_;
  std::vector<Service> services_;
  std::vector<std::string> target_names_;
  std::vector<ScheduledFault> schedule_;
  std::vector<double> fault_wall_s_;  // the store's clock when each was injected (0: skipped)
  std::unique_ptr<transport::Bus> bus_;
  std::unique_ptr<labeler::FarmClient> client_;
  std::unique_ptr<transport::Writer> intruder_control_, intruder_requests_, intruder_renewals_, intruder_results_;
  std::unique_ptr<labeler::JobStore> store_;
  std::vector<Submission> submissions_;
  std::map<std::string, std::string> job_grid_;
  std::map<std::string, JobInfo> jobs_;
  std::set<std::string> failed_reported_;
  std::vector<Duplicate> duplicates_;
  std::vector<PendingRecovery> pending_;
  int64_t windows_ = 0;
  int last_fault_ = -1;
  Rng rng_;
  std::chrono::steady_clock::time_point start_;
  LabelerChaosReport report_;
};

}  // namespace

std::vector<std::string> CheckJobResults(const JobInfo& info, const std::vector<labeler::TaskResultRow>& rows,
                                         const config::PayloadCapsFile& reference, const std::string& intruder) {
  std::vector<std::string> out;
  if (info.state != JobState::kDone) {
    out.push_back(fmt::format("{}: {} with {} of {} windows labeled", info.id, labeler::JobStateName(info.state),
                              info.done, info.total));
  }
  std::map<std::pair<std::string, int>, double> expected;
  for (const auto& m : reference.motions()) {
    for (int w = 0; w < m.cap_kg_size(); ++w) expected[{m.motion(), w}] = m.cap_kg(w);
  }
  std::vector<int> seen(std::max(0, info.total), 0);
  for (const auto& r : rows) {
    if (r.task_index < 0 || r.task_index >= info.total) {
      out.push_back(fmt::format("{}: a result for task {}, of {} tasks", info.id, r.task_index, info.total));
      continue;
    }
    ++seen[r.task_index];
    if (r.worker == intruder) {
      out.push_back(fmt::format("{}: task {} holds the intruder's result", info.id, r.task_index));
    }
    const auto it = expected.find({r.motion_name, r.window});
    if (it == expected.end()) {
      out.push_back(fmt::format("{}: task {} is {} window {}, which the in-process labels do not have", info.id,
                                r.task_index, r.motion_name, r.window));
    } else if (it->second != r.cap_kg) {
      out.push_back(fmt::format("{}: {} window {}: cap {} kg from {}, Algorithm 1 in process says {} kg", info.id,
                                r.motion_name, r.window, r.cap_kg, r.worker, it->second));
    }
  }
  for (int t = 0; t < info.total; ++t) {
    if (seen[t] != 1) out.push_back(fmt::format("{}: task {} has {} results (expected 1)", info.id, t, seen[t]));
  }
  if (static_cast<int>(expected.size()) != info.total) {
    out.push_back(fmt::format("{}: {} tasks, the in-process labels have {} windows", info.id, info.total,
                              expected.size()));
  }
  return out;
}

LabelerChaosReport RunLabelerChaos(const LabelerChaosOptions& options) { return LabelerSoak(options).Run(); }

std::string FormatLabelerChaosReport(const LabelerChaosReport& r) {
  std::string out = fmt::format("{:<18} {:>9} {:>10} {:>16}\n", "fault", "injected", "recovered", "worst recovery");
  for (int k = 0; k < kNumFaultKinds; ++k) {
    const FaultTally& t = r.faults[k];
    out += fmt::format("{:<18} {:>9} {:>10} {:>14.1f} s\n", FaultKindName(static_cast<FaultKind>(k)), t.injected,
                       t.recovered, t.worst_recovery_s);
  }
  out += fmt::format("jobs {}, windows labeled {}, duplicate results kept once {}, store integrity checks {}\n",
                     r.jobs, r.windows, r.duplicates, r.integrity_checks);
  if (r.ok()) {
    out += "invariants: all held\n";
  } else {
    out += fmt::format("invariants: {} broken\n", r.broken.size());
    constexpr size_t kShown = 20;
    for (size_t i = 0; i < std::min(kShown, r.broken.size()); ++i) out += "  BROKEN: " + r.broken[i] + "\n";
    if (r.broken.size() > kShown) out += fmt::format("  ... and {} more\n", r.broken.size() - kShown);
  }
  return out;
}

}  // namespace heft::chaos
