#include "heft/chaos/labeler_chaos.h"

#include <signal.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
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
constexpr int kCoordinator = 0;  // services_[0]; the workers follow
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
  std::vector<std::string> argv, env;
  std::string log;
  std::unique_ptr<ChildProcess> process;
  double down_until = -1;    // killed: restart then
  double paused_until = -1;  // stopped: SIGCONT then
  double crash_restart_at = -1;  // exited by itself: restart then (a back-off)
  int fault = -1;            // the kill or pause being held (index into the schedule)
};

// A submitted key and what the soak knows about it.
struct Submission {
  std::string key, grid, job;  // job empty until a reply came
  bool refused = false;        // the coordinator answered with an error
};

// A fault whose recovery is awaited: a result stored after `wall_s` (the
// store's clock), by `worker` if it names one (a worker's own fault), else
// by any worker.
struct PendingRecovery {
  int fault = 0;
  double since = 0;  // soak time the fault ended
  double wall_s = 0;
  std::string worker;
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
    try {
      while (true) {
        if (o_.stop != nullptr && o_.stop->load()) {
          Broken("the soak was interrupted (a stop signal) before every job finished", last_fault_);
          break;
        }
        const double now = Since(start_);
        const bool faults_over = now >= duration;
        // Resumes and restarts first: a pause due to end is not overtaken by
        // a kill that a slow pass let come due at the same time.
        Release(now, faults_over);
        if (!faults_over) {
          while (next_fault < schedule_.size() && schedule_[next_fault].at_s <= now) Inject(next_fault++, now);
        }
        SendOneSubmit();
        if (now >= next_poll) {
          Poll();
          next_poll = Since(start_) + 0.5;
          if (!faults_over) KeepJobsComing();
        }
        if (faults_over) {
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
    } catch (const Error& e) {
      Broken(fmt::format("the soak stopped on an error: {}", e.what()), last_fault_);
    }
    for (auto& s : services_) {
      if (s.process && s.process->running()) {
        if (s.paused_until >= 0) s.process->Signal(SIGCONT);
        s.process->Stop(10.0);
      }
    }
    std::ofstream out(o_.dir + "/broken.txt");
    for (const auto& b : report_.broken) out << b << "\n";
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
    const std::vector<std::string> base = {binary, "--domain", std::to_string(o_.domain)};
    auto add = [&](const std::string& name, std::vector<std::string> args, std::vector<std::string> env) {
      Service s;
      s.name = name;
      s.env = std::move(env);
      s.argv = base;
      s.argv.insert(s.argv.end(), args.begin(), args.end());
      s.log = o_.dir + "/logs/" + name + ".log";
      services_.push_back(std::move(s));
    };
    // max-attempts: pauses longer than the lease expire it, and kills lose
    // leases; the soak's tasks must not run out of attempts.
    add("coordinator", {"coordinator", "--db", db_, "--lease", fmt::format("{}", o_.lease_s), "--max-attempts", "1000"},
        {});
    for (int w = 0; w < o_.workers; ++w) {
      add(fmt::format("worker-{}", w), {"worker", "--id", fmt::format("worker-{}", w)}, o_.worker_env);
    }
    for (auto& s : services_) Start(s);

    for (const auto& s : services_) target_names_.push_back(s.name);
    FaultScheduleOptions so;
    so.duration_s = 60.0 * o_.minutes;
    so.mean_interval_s = o_.mean_fault_interval_s;
    so.num_targets = static_cast<int>(services_.size());
    so.max_hold_s = std::max(so.min_hold_s, 2.0 * o_.lease_s);  // up to twice the lease: many pauses outlast it
    so.kinds = LabelerFaultKinds();
    schedule_ = DrawFaultSchedule(o_.seed, so);
    fault_wall_s_.assign(schedule_.size(), 0.0);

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
  // The last fault injected at or before store time `wall_s`.
  int FaultBefore(double wall_s) const {
    int found = -1;
    for (int f = 0; f < static_cast<int>(fault_wall_s_.size()); ++f) {
      if (fault_wall_s_[f] > 0 && fault_wall_s_[f] <= wall_s) found = f;
    }
    return found;
  }
  FaultTally& Tally(int fault) { return report_.faults[static_cast<int>(schedule_[fault].kind)]; }

  void Inject(size_t index, double now) {
    ScheduledFault& f = schedule_[index];
    const int i = static_cast<int>(index);
    f.at_s = now;  // when it really came (a slow pass delays it): the descriptions say this time
    switch (f.kind) {
      case FaultKind::kKill: {
        Service& s = services_[f.target];
        if (s.down_until >= 0 || s.crash_restart_at >= 0) {
          ++Tally(i).skipped;
          return;
        }
        if (s.paused_until >= 0) ++Tally(s.fault).overtaken;  // killed while paused: the pause never ends
        s.process->Signal(SIGKILL);
        s.process->Wait(10.0);
        if (f.target == kCoordinator) CheckStoreAtRest(i);
        s.paused_until = -1;
        s.down_until = now + f.hold_s;
        s.fault = i;
        break;
      }
      case FaultKind::kPause: {
        Service& s = services_[f.target];
        if (s.down_until >= 0 || s.paused_until >= 0 || s.crash_restart_at >= 0) {
          ++Tally(i).skipped;
          return;
        }
        s.process->Signal(SIGSTOP);
        s.paused_until = now + f.hold_s;
        s.fault = i;
        break;
      }
      case FaultKind::kDuplicateRequest: {
        std::vector<int> known;
        for (int k = 0; k < static_cast<int>(submissions_.size()); ++k) {
          if (!submissions_[k].job.empty()) known.push_back(k);
        }
        if (known.empty()) {
          ++Tally(i).skipped;
          return;
        }
        duplicates_.push_back({known[rng_.UniformInt(known.size())], i, now});
        break;
      }
      case FaultKind::kIntruder:
        Intrude();
        pending_.push_back({i, now, labeler::JobStore::NowS(), ""});
        break;
      case FaultKind::kCorruptRestart: {
        Service& s = services_[kCoordinator];
        if (s.down_until >= 0 || s.paused_until >= 0 || s.crash_restart_at >= 0 || !fs::exists(db_ + "-wal")) {
          ++Tally(i).skipped;  // (no write-ahead log yet: nothing to tear)
          return;
        }
        s.process->Signal(SIGKILL);
        s.process->Wait(10.0);
        TearTheWal();
        CheckStoreAtRest(i);
        s.down_until = now + f.hold_s;
        s.fault = i;
        break;
      }
      case FaultKind::kDiskFull:
        // Not a labeler fault (LabelerFaultKinds): the cluster's param store.
        ++Tally(i).skipped;
        return;
    }
    ++Tally(i).injected;
    last_fault_ = i;
    fault_wall_s_[index] = labeler::JobStore::NowS();
  }

  // A write the kill cut short: random bytes after the write-ahead log's
  // last frame (SQLite checks each frame's checksum and salt, so a torn
  // tail is not replayed; nothing committed before may be lost).
  void TearTheWal() {
    std::ofstream out(db_ + "-wal", std::ios::binary | std::ios::app);
    for (int k = 0; k < 1000; ++k) out.put(static_cast<char>(rng_.UniformInt(256)));
  }

  // Resumes what is due (everything, once the faults are over) and restarts
  // what is down; a service that exited by itself is reported once and
  // restarted after a second.
  void Release(double now, bool all) {
    for (int t = 0; t < static_cast<int>(services_.size()); ++t) {
      Service& s = services_[t];
      const std::string own = t == kCoordinator ? "" : s.name;  // whose result shows a worker's recovery
      if (s.paused_until >= 0 && (all || now >= s.paused_until)) {
        s.process->Signal(SIGCONT);
        s.paused_until = -1;
        pending_.push_back({s.fault, now, labeler::JobStore::NowS(), own});
      }
      if (s.down_until >= 0 && (all || now >= s.down_until)) {
        Start(s);
        s.down_until = -1;
        if (t == kCoordinator) live_check_pending_ = true;
        pending_.push_back({s.fault, now, labeler::JobStore::NowS(), own});
      }
      if (s.crash_restart_at >= 0 && now >= s.crash_restart_at) {
        Start(s);
        s.crash_restart_at = -1;
        if (t == kCoordinator) live_check_pending_ = true;
      }
      if (s.down_until < 0 && s.paused_until < 0 && s.crash_restart_at < 0 && !s.process->running()) {
        if (crashed_.insert(s.name).second) {
          Broken(fmt::format("{} exited by itself ({}); see {}", s.name, s.process->Describe(), s.log), last_fault_);
        }
        if (t == kCoordinator) CheckStoreAtRest(last_fault_);
        s.crash_restart_at = now + 1.0;
      }
    }
  }

  // After a kill, before the restart: the files as the crash left them,
  // checked on a copy (opening the store itself would run SQLite's
  // recovery in this process, not in the restarted coordinator).
  void CheckStoreAtRest(int fault) {
    const std::string copy_dir = o_.dir + "/integrity";
    std::error_code ec;
    fs::remove_all(copy_dir, ec);
    fs::create_directories(copy_dir, ec);
    const std::string copy = copy_dir + "/jobs.db";
    for (const std::string suffix : {"", "-wal"}) {
      if (fs::exists(db_ + suffix)) fs::copy_file(db_ + suffix, copy + suffix, fs::copy_options::overwrite_existing, ec);
    }
    try {
      if (fs::exists(copy)) labeler::JobStore::Open(copy)->CheckIntegrity();
    } catch (const Error& e) {
      Broken(fmt::format("the job store fails its integrity check after the kill: {}", e.what()), fault);
    }
    ++report_.integrity_checks;
  }

  // After the restarted coordinator answered (it has opened and recovered
  // the store).
  void CheckLiveStore() {
    try {
      labeler::JobStore::Open(db_)->CheckIntegrity();
    } catch (const Error& e) {
      Broken(fmt::format("the job store fails its integrity check after a coordinator restart: {}", e.what()),
             last_fault_);
    }
    ++report_.integrity_checks;
  }

  // One SUBMIT per pass (a key with no reply yet, else a resent one), so a
  // coordinator that is down holds the pass up by one short time-out.
  void SendOneSubmit() {
    if (live_check_pending_) {
      labeler::ControlRequest status;
      status.set_op(labeler::ControlRequest::STATUS);
      try {
        client_->Call(status, 1.0);
      } catch (const Error&) {
        return;  // not up yet
      }
      live_check_pending_ = false;
      CheckLiveStore();
      return;
    }
    for (auto& sub : submissions_) {
      if (!sub.job.empty() || sub.refused) continue;
      std::string error;
      sub.job = Submit(sub, &error);
      if (!sub.job.empty()) job_grid_[sub.job] = sub.grid;
      if (!error.empty()) {
        sub.refused = true;
        Broken(fmt::format("submit key '{}' was refused: {}", sub.key, error), last_fault_);
      }
      return;
    }
    if (duplicates_.empty()) return;
    Duplicate dup = duplicates_.front();
    const Submission& sub = submissions_[dup.submission];
    std::string error;
    const std::string job = Submit(sub, &error);
    if (job.empty() && error.empty()) return;  // no reply: again next pass
    duplicates_.erase(duplicates_.begin());
    if (job != sub.job) {
      Broken(fmt::format("submit key '{}' made {} and, sent again, got {}", sub.key, sub.job,
                         job.empty() ? "the error: " + error : job),
             dup.fault);
      return;
    }
    Recovered(dup.fault, Since(start_) - dup.since);
  }

  // A SUBMIT of `sub`'s key; the job id, or "" with `error` empty if no
  // reply came, or "" with the coordinator's error.
  std::string Submit(const Submission& sub, std::string* error) {
    labeler::ControlRequest req;
    req.set_op(labeler::ControlRequest::SUBMIT);
    *req.mutable_spec() = specs_.at(sub.grid);
    for (const auto& t : tasks_) *req.add_tasks() = t;
    req.set_submit_key(sub.key);
    try {
      return client_->Call(req, 1.0).job_id();
    } catch (const Error& e) {
      if (!client_->last_call_timed_out()) *error = e.what();
      return "";
    }
  }

  // Keeps two jobs unfinished while faults are injected.
  void KeepJobsComing() {
    int open = 0;
    for (const auto& sub : submissions_) {
      if (sub.refused) continue;
      const auto it = jobs_.find(sub.job);
      if (sub.job.empty() || it == jobs_.end() || it->second.state != JobState::kDone) ++open;
    }
    while (open < 2) {
      Submission sub;
      sub.key = fmt::format("chaos-{}-{}", o_.seed, submissions_.size());
      sub.grid = Grids()[submissions_.size() % Grids().size()];
      submissions_.push_back(sub);
      ++open;
    }
  }

  // The store, read through a connection of its own that closes again (a
  // connection held across a coordinator kill would spare the restarted
  // coordinator its recovery).
  void Poll() {
    // Not while the coordinator is down: the soak's connection would run
    // SQLite's recovery of the killed coordinator's files itself.
    const Service& c = services_[kCoordinator];
    if (!fs::exists(db_) || c.down_until >= 0 || c.crash_restart_at >= 0) return;
    try {
      auto store = labeler::JobStore::Open(db_);
      jobs_.clear();
      for (const auto& job : store->ListJobs()) jobs_[job.id] = job;
      if (pending_.empty()) return;
      // Results of the jobs that can have one newer than the oldest fault.
      double oldest = pending_.front().wall_s;
      for (const auto& p : pending_) oldest = std::min(oldest, p.wall_s);
      std::vector<labeler::TaskResultRow> recent;
      for (const auto& [id, job] : jobs_) {
        if (job.state == JobState::kDone && job.finished_s < oldest) continue;
        for (const auto& r : store->Results(id)) {
          if (r.finished_s > oldest) recent.push_back(r);
        }
      }
      const double now = Since(start_);
      for (size_t p = 0; p < pending_.size();) {
        const PendingRecovery& pr = pending_[p];
        bool seen = false;
        for (const auto& r : recent) {
          seen |= r.finished_s > pr.wall_s && (pr.worker.empty() || r.worker == pr.worker);
        }
        if (seen) {
          Recovered(pr.fault, now - pr.since);
          pending_.erase(pending_.begin() + static_cast<long>(p));
        } else {
          ++p;
        }
      }
    } catch (const Error&) {
      // The coordinator is creating or migrating it: next poll.
    }
  }

  void Recovered(int fault, double seconds) {
    FaultTally& t = Tally(fault);
    ++t.recovered;
    t.worst_recovery_s = std::max(t.worst_recovery_s, seconds);
  }

  bool AllSettled() {
    if (!duplicates_.empty()) return false;
    for (const auto& sub : submissions_) {
      if (sub.refused) continue;
      if (sub.job.empty()) return false;
      const auto it = jobs_.find(sub.job);
      if (it == jobs_.end()) return false;
      if (it->second.state != JobState::kDone && it->second.state != JobState::kFailed) return false;
    }
    return !submissions_.empty();
  }

  // From a DDS participant of its own: junk on every topic the services
  // read, and well-formed lies: results for leases it never had, a renewal
  // of leases nobody holds, a greedy lease request, grants of made-up
  // leases and revocations of real-looking ones to the workers. (Replies to
  // clients are not forged: the farm does not authenticate its peers, so a
  // forged reply would be believed.)
  void Intrude() {
    if (!intruder_bus_) {
      intruder_bus_ = transport::MakeDdsBus(o_.domain);
      for (const char* topic : {labeler::kControlTopic, labeler::kLeaseRequestTopic, labeler::kLeaseRenewalTopic,
                                labeler::kResultTopic}) {
        intruder_[topic] = intruder_bus_->CreateWriter(topic, labeler::FarmQos());
      }
      intruder_[labeler::kLeaseGrantTopic] =
          intruder_bus_->CreateWriter(labeler::kLeaseGrantTopic, labeler::FarmWorkerQos());
      intruder_[labeler::kLeaseRevocationTopic] =
          intruder_bus_->CreateWriter(labeler::kLeaseRevocationTopic, labeler::FarmWorkerQos());
    }
    const std::string junk = "\xff\xff\xff\xff chaos: not protobuf";
    for (auto& [topic, writer] : intruder_) writer->Write(kIntruderId, junk);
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
      intruder_[labeler::kResultTopic]->Write(kIntruderId, r.SerializeAsString());
    }
    labeler::LeaseRenewal renewal;
    renewal.set_worker_id(kIntruderId);
    renewal.add_lease_ids(424242);
    intruder_[labeler::kLeaseRenewalTopic]->Write(kIntruderId, renewal.SerializeAsString());
    labeler::LeaseRequest greedy;
    greedy.set_worker_id(std::string(kIntruderId) + "-greedy");
    greedy.set_max_tasks(1000000);
    intruder_[labeler::kLeaseRequestTopic]->Write(kIntruderId, greedy.SerializeAsString());
    for (int w = 0; w < o_.workers; ++w) {
      const std::string worker = fmt::format("worker-{}", w);
      labeler::LeaseRevocation revoke;
      revoke.set_worker_id(worker);
      revoke.add_lease_ids(static_cast<int64_t>(rng_.UniformInt(1000)) + 1);
      revoke.set_reason("chaos: a revocation nobody sent");
      intruder_[labeler::kLeaseRevocationTopic]->Write(worker, revoke.SerializeAsString());
      labeler::LeaseGrant grant;
      grant.set_worker_id(worker);
      grant.set_request_id(rng_.NextU64());
      grant.set_lease_s(o_.lease_s);
      intruder_[labeler::kLeaseGrantTopic]->Write(worker, grant.SerializeAsString());
    }
  }

  void FinalChecks() {
    CheckLiveStore();
    std::vector<JobInfo> stored;
    auto store = labeler::JobStore::Open(db_);
    stored = store->ListJobs();
    std::set<std::string> made;
    int asked = 0;
    for (const auto& sub : submissions_) {
      if (sub.refused) continue;
      ++asked;
      if (!sub.job.empty()) made.insert(sub.job);
    }
    if (static_cast<int>(made.size()) != asked) {
      Broken(fmt::format("{} submit keys made {} distinct jobs", asked, made.size()), last_fault_);
    }
    for (const auto& job : stored) {
      const auto grid = job_grid_.find(job.id);
      if (grid == job_grid_.end()) {
        Broken(fmt::format("{} is in the store but no submit key made it", job.id), FaultBefore(job.created_s));
        continue;
      }
      const auto rows = store->Results(job.id);
      for (const auto& line : CheckJobResults(job, rows, references_.at(grid->second), kIntruderId)) {
        // Blamed on the fault before the row it is about, else before the job's end.
        double when = job.finished_s > 0 ? job.finished_s : labeler::JobStore::NowS();
        for (const auto& r : rows) {
          if (line.find(fmt::format(" {} window {}:", r.motion_name, r.window)) != std::string::npos) when = r.finished_s;
        }
        Broken(line, FaultBefore(when));
      }
      ++report_.jobs;
      report_.windows += static_cast<int>(rows.size());
      report_.duplicates += job.duplicates;
    }
    // Faults whose recovery the end of the soak overtook (nothing was left
    // to label) are counted apart, not as recovered.
    for (const auto& p : pending_) ++Tally(p.fault).overtaken;
    pending_.clear();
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
  std::vector<double> fault_wall_s_;  // the store's clock when each was injected (0: not injected)
  std::unique_ptr<transport::Bus> bus_, intruder_bus_;
  std::unique_ptr<labeler::FarmClient> client_;
  std::map<std::string, std::unique_ptr<transport::Writer>> intruder_;
  std::vector<Submission> submissions_;
  std::map<std::string, std::string> job_grid_;
  std::map<std::string, JobInfo> jobs_;
  std::set<std::string> crashed_;
  std::vector<Duplicate> duplicates_;
  std::vector<PendingRecovery> pending_;
  bool live_check_pending_ = false;  // a restarted coordinator's store, once it answers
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

std::vector<FaultKind> LabelerFaultKinds() {
  return {FaultKind::kKill, FaultKind::kPause, FaultKind::kDuplicateRequest, FaultKind::kIntruder,
          FaultKind::kCorruptRestart};
}

LabelerChaosReport RunLabelerChaos(const LabelerChaosOptions& options) { return LabelerSoak(options).Run(); }

std::string FormatLabelerChaosReport(const LabelerChaosReport& r) {
  std::string out = FormatFaultTable(LabelerFaultKinds(), r.faults);
  out += fmt::format("jobs {}, windows labeled {}, duplicate results kept once {}, store integrity checks {}\n",
                     r.jobs, r.windows, r.duplicates, r.integrity_checks);
  out += FormatBrokenInvariants(r.broken);
  return out;
}

}  // namespace heft::chaos
