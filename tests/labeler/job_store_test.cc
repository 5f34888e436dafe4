#include "heft/labeler/job_store.h"

#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "tests/testing/test_paths.h"

namespace heft::labeler {
namespace {

namespace fs = std::filesystem;
using testing::ErrorOf;

bool Contains(const std::string& haystack, const std::string& needle) {
  return haystack.find(needle) != std::string::npos;
}

// motions x windows tasks, motion-major: task i is motion i / windows, window i % windows.
std::vector<TaskSpec> Grid(int motions, int windows) {
  std::vector<TaskSpec> tasks;
  for (int m = 0; m < motions; ++m) {
    for (int w = 0; w < windows; ++w) tasks.push_back({m, "clip_" + std::to_string(m), w});
  }
  return tasks;
}

// Every field of a job, for comparing two reads of it.
std::string Describe(const JobInfo& j) {
  return fmt::format("{} {} total={} done={} leased={} queued={} dup={} created={} finished={} spec={}", j.id,
                     JobStateName(j.state), j.total, j.done, j.leased, j.queued, j.duplicates, j.created_s,
                     j.finished_s, j.spec);
}

std::string Describe(const std::vector<TaskResultRow>& rows) {
  std::string out;
  for (const auto& r : rows) {
    out += fmt::format("[{} m{} {} w{} cap={} n={} by {} lease {} at {}]", r.task_index, r.motion_index,
                       r.motion_name, r.window, r.cap_kg, r.rollouts, r.worker, r.lease_id, r.finished_s);
  }
  return out;
}

std::vector<int> TaskIndices(const std::vector<Lease>& leases) {
  std::vector<int> out;
  for (const auto& l : leases) out.push_back(l.task_index);
  return out;
}

// Direct SQLite access, to plant files the store must refuse and to look
// under it.
// The SQLite error of running `sql` on `path` ("" if it succeeds).
std::string RawExecError(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* error = nullptr;
  const int rc = sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &error);
  std::string message = rc == SQLITE_OK ? "" : (error != nullptr ? error : "error");
  sqlite3_free(error);
  sqlite3_close(db);
  return message;
}

// Runs `sql`; an SQLite error fails the test.
void RawExec(const std::string& path, const std::string& sql) {
  const std::string error = RawExecError(path, sql);
  EXPECT_EQ(error, "") << sql;
}

int64_t RawInt(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
  EXPECT_EQ(sqlite3_step(stmt), SQLITE_ROW) << sql;
  const int64_t value = sqlite3_column_int64(stmt, 0);
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return value;
}

std::string RawText(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &stmt, nullptr), SQLITE_OK) << sql;
  EXPECT_EQ(sqlite3_step(stmt), SQLITE_ROW) << sql;
  const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0));
  std::string value = text == nullptr ? "" : text;
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  return value;
}

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// A forked child that runs `body` and reports int32s up a pipe. SQLite
// connections must not cross a fork, so no JobStore may be open in the
// parent when it forks: each side opens its own afterwards.
class Child {
 public:
  explicit Child(const std::function<void(int fd)>& body) {
    int fds[2];
    HEFT_CHECK(pipe(fds) == 0);
    pid_ = fork();
    HEFT_CHECK(pid_ >= 0);
    if (pid_ == 0) {
      close(fds[0]);
      int rc = 0;
      try {
        body(fds[1]);
      } catch (const std::exception& e) {
        fprintf(stderr, "child: %s\n", e.what());
        rc = 1;
      }
      // _exit: the parent's gtest state and atexit handlers are not the child's to run.
      _exit(rc);
    }
    close(fds[1]);
    fd_ = fds[0];
  }
  ~Child() {
    if (fd_ >= 0) close(fd_);
    if (pid_ > 0 && !reaped_) {
      kill(pid_, SIGKILL);
      Wait();
    }
  }

  static void Send(int fd, int32_t value) { HEFT_CHECK(write(fd, &value, sizeof(value)) == sizeof(value)); }

  // The next value, or nullopt at end of stream.
  std::optional<int32_t> Receive() {
    int32_t value = 0;
    size_t got = 0;
    while (got < sizeof(value)) {
      const ssize_t n = read(fd_, reinterpret_cast<char*>(&value) + got, sizeof(value) - got);
      if (n <= 0) return std::nullopt;
      got += static_cast<size_t>(n);
    }
    return value;
  }
  std::vector<int32_t> ReceiveAll() {
    std::vector<int32_t> out;
    while (auto v = Receive()) out.push_back(*v);
    return out;
  }

  void Kill() { kill(pid_, SIGKILL); }
  // The raw waitpid status.
  int Wait() {
    int status = 0;
    HEFT_CHECK(waitpid(pid_, &status, 0) == pid_);
    reaped_ = true;
    return status;
  }

 private:
  pid_t pid_ = -1;
  int fd_ = -1;
  bool reaped_ = false;
};

// Makes every LeaseTasks call pause between choosing its tasks and leasing
// them, so that racing callers would collide if the transaction let them.
class LeasePause {
 public:
  LeasePause() { setenv("HEFT_FAULT_LEASE_PAUSE_MS", "2", 1); }
  ~LeasePause() { unsetenv("HEFT_FAULT_LEASE_PAUSE_MS"); }
};

TEST(JobStore, CreatedJobsAreListedOldestFirstWithTheirSpecAndCounts) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  EXPECT_TRUE(store->ListJobs().empty());
  const std::string spec_a("spec\0with a zero byte", 21);
  EXPECT_EQ(store->CreateJob(spec_a, Grid(2, 3), 100.0), "job-0001");
  EXPECT_EQ(store->CreateJob("b", Grid(1, 1), 200.0), "job-0002");

  const JobInfo a = store->GetJob("job-0001");
  EXPECT_EQ(a.id, "job-0001");
  EXPECT_EQ(a.state, JobState::kQueued);
  EXPECT_EQ(a.total, 6);
  EXPECT_EQ(a.queued, 6);
  EXPECT_EQ(a.leased, 0);
  EXPECT_EQ(a.done, 0);
  EXPECT_EQ(a.duplicates, 0);
  EXPECT_EQ(a.created_s, 100.0);
  EXPECT_EQ(a.finished_s, 0.0);
  EXPECT_EQ(a.spec, spec_a);

  const auto jobs = store->ListJobs();
  ASSERT_EQ(jobs.size(), 2u);
  EXPECT_EQ(Describe(jobs[0]), Describe(a));
  EXPECT_EQ(jobs[1].id, "job-0002");
  EXPECT_EQ(jobs[1].total, 1);
  EXPECT_EQ(jobs[1].spec, "b");
  EXPECT_TRUE(store->Results("job-0001").empty());
  store->CheckIntegrity();
}

TEST(JobStore, OpenCreatesAWalDatabaseWithASchemaVersion) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  {
    auto store = JobStore::Open(path);
    store->CreateJob("s", Grid(1, 1), 1.0);
    // Open while the store is: the WAL file exists until the last connection closes.
    EXPECT_TRUE(fs::exists(path + "-wal"));
    EXPECT_EQ(RawInt(path, "SELECT value FROM meta WHERE key = 'schema_version'"), JobStore::kSchemaVersion);
  }
  // journal_mode=WAL persists in the file's header (bytes 18 and 19 are 2).
  const std::string header = ReadBytes(path).substr(0, 20);
  EXPECT_EQ(header.substr(0, 16), std::string("SQLite format 3\0", 16));
  EXPECT_EQ(header[18], 2);
  EXPECT_EQ(header[19], 2);
}

TEST(JobStore, LeasesTheOldestJobsTasksFirstInTaskOrderUpToMaxTasks) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string first = store->CreateJob("1", Grid(1, 3), 10.0);
  const std::string second = store->CreateJob("2", Grid(2, 1), 20.0);

  const auto a = store->LeaseTasks("w1", 2, 30.0, 100.0);
  ASSERT_EQ(a.size(), 2u);
  EXPECT_EQ(TaskIndices(a), (std::vector<int>{0, 1}));
  EXPECT_EQ(a[0].job_id, first);
  EXPECT_EQ(a[1].motion_name, "clip_0");
  EXPECT_EQ(a[1].window, 1);
  EXPECT_EQ(a[0].expires_s, 130.0);
  EXPECT_EQ(a[0].attempt, 1);
  EXPECT_NE(a[0].lease_id, a[1].lease_id);
  EXPECT_EQ(store->GetJob(first).state, JobState::kRunning);
  EXPECT_EQ(store->GetJob(first).leased, 2);
  EXPECT_EQ(store->GetJob(second).state, JobState::kQueued);

  // The rest of the first job, then the second job's tasks, in one call.
  const auto b = store->LeaseTasks("w2", 5, 30.0, 100.0);
  ASSERT_EQ(b.size(), 3u);
  EXPECT_EQ(b[0].job_id, first);
  EXPECT_EQ(b[0].task_index, 2);
  EXPECT_EQ(b[1].job_id, second);
  EXPECT_EQ(b[1].task_index, 0);
  EXPECT_EQ(b[2].task_index, 1);
  EXPECT_EQ(b[2].motion_index, 1);
  EXPECT_EQ(b[2].motion_name, "clip_1");

  EXPECT_TRUE(store->LeaseTasks("w3", 4, 30.0, 100.0).empty());
  std::set<int64_t> ids;
  for (const auto& l : a) ids.insert(l.lease_id);
  for (const auto& l : b) ids.insert(l.lease_id);
  EXPECT_EQ(ids.size(), 5u);
}

TEST(JobStore, NoTaskIsLeasedTwiceByTwoThreadsOnTwoConnections) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const int kTasks = 200;
  JobStore::Open(path)->CreateJob("s", Grid(20, kTasks / 20), 1.0);

  auto store_a = JobStore::Open(path);
  auto store_b = JobStore::Open(path);
  LeasePause pause;
  std::atomic<bool> go{false};
  // Each side takes its first lease, then waits for the other's, so both
  // hold leases however a loaded machine schedules them; then they race.
  std::atomic<int> first_leases{0};
  auto lease_all = [&](JobStore* store, const std::string& worker, std::vector<Lease>* out) {
    while (!go) std::this_thread::yield();
    for (int i = 0;; ++i) {
      std::vector<Lease> got;
      try {
        got = store->LeaseTasks(worker, 1 + i % 3, 60.0, 5.0);
      } catch (const Error& e) {
        ADD_FAILURE() << worker << ": " << e.what();
        if (i == 0) ++first_leases;  // never leaves the other side waiting
        return;
      }
      if (i == 0) {
        ++first_leases;
        while (first_leases < 2) std::this_thread::yield();
      }
      if (got.empty()) return;
      out->insert(out->end(), got.begin(), got.end());
      // A worker's work between leases. Without it one side starves: SQLite's
      // write lock is not fair, and the waiter sleeps in its busy handler
      // while the holder takes the lock again at once.
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  };
  std::vector<Lease> a, b;
  std::thread ta(lease_all, store_a.get(), "a", &a);
  std::thread tb(lease_all, store_b.get(), "b", &b);
  go = true;
  ta.join();
  tb.join();

  std::map<int, int> times_leased;
  std::set<int64_t> lease_ids;
  for (const auto* side : {&a, &b}) {
    for (const auto& l : *side) {
      ++times_leased[l.task_index];
      lease_ids.insert(l.lease_id);
      EXPECT_EQ(l.attempt, 1) << "task " << l.task_index;
    }
  }
  EXPECT_EQ(static_cast<int>(times_leased.size()), kTasks);
  for (const auto& [task, n] : times_leased) EXPECT_EQ(n, 1) << "task " << task;
  EXPECT_EQ(static_cast<int>(lease_ids.size()), kTasks);
  EXPECT_GT(a.size(), 0u);
  EXPECT_GT(b.size(), 0u);
  EXPECT_EQ(store_a->GetJob("job-0001").leased, kTasks);
}

TEST(JobStore, NoTaskIsLeasedTwiceByTwoProcesses) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const int kTasks = 200;
  JobStore::Open(path)->CreateJob("s", Grid(10, kTasks / 10), 1.0);  // closed again before the fork

  // Leases until the queue is empty; `after_first` runs once, after the
  // first lease.
  auto lease_all = [&path](const std::string& worker, const std::function<void(const Lease&)>& take,
                           const std::function<void()>& after_first) {
    auto store = JobStore::Open(path);
    for (int i = 0;; ++i) {
      auto got = store->LeaseTasks(worker, 1 + i % 2, 60.0, 5.0);
      if (got.empty()) return;
      for (const auto& l : got) take(l);
      if (i == 0) after_first();
      std::this_thread::sleep_for(std::chrono::milliseconds(1));  // the work (see the threads test)
    }
  };
  LeasePause pause;  // the child inherits it
  // A child that died before reading "go" must fail the test, not kill it.
  signal(SIGPIPE, SIG_IGN);
  // Each side takes its first lease, then they meet, so both hold leases
  // however the scheduler orders them (on a loaded machine one side could
  // otherwise drain the queue before the other starts); then they race.
  int leased_pipe[2], go_pipe[2];
  ASSERT_EQ(pipe(leased_pipe), 0);
  ASSERT_EQ(pipe(go_pipe), 0);
  Child child([&](int fd) {
    close(leased_pipe[0]);
    close(go_pipe[1]);
    lease_all(
        "child",
        [fd](const Lease& l) {
          Child::Send(fd, l.task_index);
          Child::Send(fd, l.attempt);
        },
        [&] {
          Child::Send(leased_pipe[1], 1);
          int32_t go = 0;
          HEFT_CHECK(read(go_pipe[0], &go, sizeof(go)) == static_cast<ssize_t>(sizeof(go)));
        });
  });
  close(leased_pipe[1]);
  close(go_pipe[0]);

  std::map<int, int> times_leased;
  int parent_leases = 0;
  lease_all(
      "parent",
      [&](const Lease& l) {
        ++times_leased[l.task_index];
        ++parent_leases;
        EXPECT_EQ(l.attempt, 1);
      },
      [&] {
        int32_t leased = 0;
        ASSERT_EQ(read(leased_pipe[0], &leased, sizeof(leased)), static_cast<ssize_t>(sizeof(leased)));
        const int32_t go = 1;
        ASSERT_EQ(write(go_pipe[1], &go, sizeof(go)), static_cast<ssize_t>(sizeof(go)));
      });
  close(leased_pipe[0]);
  close(go_pipe[1]);
  const std::vector<int32_t> from_child = child.ReceiveAll();
  const int status = child.Wait();
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "child status " << status;
  ASSERT_EQ(from_child.size() % 2, 0u);
  for (size_t i = 0; i < from_child.size(); i += 2) {
    ++times_leased[from_child[i]];
    EXPECT_EQ(from_child[i + 1], 1) << "task " << from_child[i];
  }
  EXPECT_EQ(static_cast<int>(times_leased.size()), kTasks);
  for (const auto& [task, n] : times_leased) EXPECT_EQ(n, 1) << "task " << task;
  EXPECT_GT(parent_leases, 0);
  EXPECT_GT(from_child.size(), 0u);
  EXPECT_EQ(JobStore::Open(path)->GetJob("job-0001").leased, kTasks);
}

TEST(JobStore, RenewExtendsOnlyTheWorkersOwnUnexpiredLeases) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 4), 0.0);
  const auto mine = store->LeaseTasks("w1", 2, 10.0, 0.0);  // expire at 10
  const auto theirs = store->LeaseTasks("w2", 1, 10.0, 0.0);
  ASSERT_EQ(mine.size(), 2u);
  ASSERT_EQ(theirs.size(), 1u);

  // Heartbeat at 8 moves the expiry to 18: an expiry sweep at 12 leaves them.
  EXPECT_TRUE(store->RenewLeases("w1", {mine[0].lease_id, mine[1].lease_id}, 10.0, 8.0).empty());
  EXPECT_EQ(store->ExpireLeases(12.0), 1);  // only w2's
  EXPECT_EQ(store->GetJob(job).leased, 2);

  // Someone else's lease, an unknown one and an expired one are not renewed.
  const int64_t unknown = 999999;
  EXPECT_EQ(store->RenewLeases("w2", {mine[0].lease_id, unknown}, 10.0, 12.0),
            (std::vector<int64_t>{mine[0].lease_id, unknown}));
  EXPECT_EQ(store->RenewLeases("w1", {mine[0].lease_id, mine[1].lease_id}, 10.0, 18.0),
            (std::vector<int64_t>{mine[0].lease_id, mine[1].lease_id}));
  // A finished task's lease is not renewed either: the worker is told to drop it.
  EXPECT_EQ(store->RecordResult(job, theirs[0].task_index, theirs[0].lease_id, "w2", 5.0, 3, 12.0),
            ResultOutcome::kAccepted);
  EXPECT_EQ(store->RenewLeases("w2", {theirs[0].lease_id}, 10.0, 12.0),
            (std::vector<int64_t>{theirs[0].lease_id}));
}

TEST(JobStore, ExpiredLeasesGoBackToTheQueueAndAreLeasedAgainInTaskOrder) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 3), 0.0);
  const auto first = store->LeaseTasks("w1", 2, 10.0, 0.0);
  EXPECT_EQ(store->ExpireLeases(9.99), 0);
  EXPECT_EQ(store->ExpireLeases(10.0), 2);  // expiry is inclusive
  EXPECT_EQ(store->GetJob(job).queued, 3);
  EXPECT_EQ(store->ExpireLeases(100.0), 0);

  const auto again = store->LeaseTasks("w2", 3, 10.0, 11.0);
  EXPECT_EQ(TaskIndices(again), (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(again[0].attempt, 2);
  EXPECT_EQ(again[1].attempt, 2);
  EXPECT_EQ(again[2].attempt, 1);
  EXPECT_GT(again[0].lease_id, first[1].lease_id);
  EXPECT_EQ(store->GetJob(job).state, JobState::kRunning);
}

TEST(JobStore, TwoWorkersOnOneExpiredLeaseKeepTheFirstResultAndCountTheDuplicate) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  // Either may report first: the late worker on the expired lease, or the one that took it over.
  for (const bool late_first : {true, false}) {
    const std::string job = store->CreateJob("s", Grid(1, 1), 0.0);
    const Lease late = store->LeaseTasks("late", 1, 10.0, 0.0).at(0);
    EXPECT_EQ(store->ExpireLeases(20.0), 1);
    const Lease takeover = store->LeaseTasks("takeover", 1, 10.0, 20.0).at(0);
    ASSERT_EQ(takeover.job_id, job);
    const Lease& winner = late_first ? late : takeover;
    const Lease& loser = late_first ? takeover : late;
    const std::string winner_name = late_first ? "late" : "takeover";
    const std::string loser_name = late_first ? "takeover" : "late";

    EXPECT_EQ(store->RecordResult(job, 0, winner.lease_id, winner_name, 20.0, 3, 25.0), ResultOutcome::kAccepted);
    EXPECT_EQ(store->RecordResult(job, 0, loser.lease_id, loser_name, 20.0, 3, 26.0), ResultOutcome::kDuplicate);
    // A third report (a retry) is counted too.
    EXPECT_EQ(store->RecordResult(job, 0, loser.lease_id, loser_name, 20.0, 3, 27.0), ResultOutcome::kDuplicate);

    const JobInfo info = store->GetJob(job);
    EXPECT_EQ(info.duplicates, 2);
    EXPECT_EQ(info.done, 1);
    EXPECT_EQ(info.state, JobState::kDone);
    const auto rows = store->Results(job);
    ASSERT_EQ(rows.size(), 1u);
    EXPECT_EQ(rows[0].worker, winner_name);
    EXPECT_EQ(rows[0].lease_id, winner.lease_id);
    EXPECT_EQ(rows[0].finished_s, 25.0);
  }
}

TEST(JobStore, TwoConnectionsReportingOneTaskAtOnceStoreOneResult) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  auto a = JobStore::Open(path);
  auto b = JobStore::Open(path);
  for (int round = 0; round < 10; ++round) {
    const std::string job = a->CreateJob("s", Grid(1, 1), 0.0);
    const Lease old_lease = a->LeaseTasks("a", 1, 10.0, 0.0).at(0);
    a->ExpireLeases(10.0);
    const Lease new_lease = b->LeaseTasks("b", 1, 10.0, 10.0).at(0);
    std::atomic<int> ready{0};
    ResultOutcome out_a{}, out_b{};
    auto report = [&ready](JobStore* s, const std::string& job_id, const Lease& l, const std::string& worker,
                           ResultOutcome* out) {
      ++ready;
      while (ready < 2) std::this_thread::yield();
      *out = s->RecordResult(job_id, 0, l.lease_id, worker, 10.0, 4, 12.0);
    };
    std::thread ta(report, a.get(), job, old_lease, "a", &out_a);
    std::thread tb(report, b.get(), job, new_lease, "b", &out_b);
    ta.join();
    tb.join();
    ASSERT_NE(out_a, out_b) << "round " << round;
    EXPECT_TRUE(out_a == ResultOutcome::kAccepted || out_a == ResultOutcome::kDuplicate);
    EXPECT_TRUE(out_b == ResultOutcome::kAccepted || out_b == ResultOutcome::kDuplicate);
    const auto rows = a->Results(job);
    ASSERT_EQ(rows.size(), 1u);
    EXPECT_EQ(rows[0].worker, out_a == ResultOutcome::kAccepted ? "a" : "b");
    EXPECT_EQ(rows[0].lease_id, out_a == ResultOutcome::kAccepted ? old_lease.lease_id : new_lease.lease_id);
    EXPECT_EQ(b->GetJob(job).duplicates, 1);
  }
}

TEST(JobStore, AJobIsDoneWhenItsLastTaskHasAResult) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 3), 0.0);
  const auto leases = store->LeaseTasks("w", 3, 10.0, 0.0);
  // Out of order: Results() still lists them by task.
  for (int i : {2, 0}) {
    EXPECT_EQ(store->RecordResult(job, i, leases[i].lease_id, "w", 5.0 * i, 1 + i, 1.0 + i),
              ResultOutcome::kAccepted);
    EXPECT_EQ(store->GetJob(job).state, JobState::kRunning);
  }
  EXPECT_EQ(store->GetJob(job).finished_s, 0.0);
  EXPECT_EQ(store->RecordResult(job, 1, leases[1].lease_id, "w", 30.0, 1, 9.0), ResultOutcome::kAccepted);
  const JobInfo info = store->GetJob(job);
  EXPECT_EQ(info.state, JobState::kDone);
  EXPECT_EQ(info.done, 3);
  EXPECT_EQ(info.leased, 0);
  EXPECT_EQ(info.finished_s, 9.0);
  const auto rows = store->Results(job);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0].task_index, 0);
  EXPECT_EQ(rows[0].cap_kg, 0.0);
  EXPECT_EQ(rows[1].cap_kg, 30.0);
  EXPECT_EQ(rows[2].cap_kg, 10.0);
  EXPECT_EQ(rows[2].rollouts, 3);
  EXPECT_EQ(rows[2].window, 2);
  EXPECT_EQ(rows[2].motion_name, "clip_0");
  EXPECT_EQ(rows[2].finished_s, 3.0);
  EXPECT_TRUE(store->LeaseTasks("w", 1, 10.0, 10.0).empty());
}

TEST(JobStore, KillNineWhileRecordingKeepsEveryCommittedResultAndTheJobStillFinishes) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const int kTasks = 1000;
  const std::string job = JobStore::Open(path)->CreateJob("s", Grid(10, kTasks / 10), 0.0);
  auto cap_of = [](int task) { return 5.0 * (task % 7); };

  // Each round a worker-and-coordinator child takes over the previous one's
  // expired leases, records results one transaction each, reporting each
  // after its commit, and is killed at an arbitrary point.
  std::set<int> confirmed;
  for (int round = 1; round <= 3; ++round) {
    const double now = 1000.0 * round;
    Child child([&](int fd) {
      auto store = JobStore::Open(path);
      store->ExpireLeases(now);
      const auto leases = store->LeaseTasks("child" + std::to_string(round), kTasks, 100.0, now);
      for (const auto& l : leases) {
        store->RecordResult(job, l.task_index, l.lease_id, "child" + std::to_string(round), cap_of(l.task_index),
                            1 + l.task_index % 7, now + 1);
        Child::Send(fd, l.task_index);
      }
    });
    for (int i = 0; i < 40; ++i) {
      const auto task = child.Receive();
      ASSERT_TRUE(task) << "child ended early in round " << round;
      confirmed.insert(*task);
    }
    child.Kill();
    const int status = child.Wait();
    ASSERT_TRUE(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL) << "status " << status;
    // Reports already in the pipe were committed before the kill.
    for (int32_t task : child.ReceiveAll()) confirmed.insert(task);

    auto store = JobStore::Open(path);
    store->CheckIntegrity();
    const auto rows = store->Results(job);
    std::set<int> stored;
    for (const auto& r : rows) {
      stored.insert(r.task_index);
      EXPECT_EQ(r.cap_kg, cap_of(r.task_index)) << "task " << r.task_index;
      EXPECT_EQ(r.rollouts, 1 + r.task_index % 7) << "task " << r.task_index;
      EXPECT_EQ(r.worker.rfind("child", 0), 0u) << r.worker;
    }
    for (int task : confirmed) EXPECT_TRUE(stored.count(task)) << "round " << round << ": lost task " << task;
    // At most the one transaction in flight at the kill committed unreported.
    EXPECT_LE(stored.size(), confirmed.size() + static_cast<size_t>(round));
    const JobInfo info = store->GetJob(job);
    EXPECT_EQ(info.done, static_cast<int>(rows.size()));
    EXPECT_EQ(info.leased + info.done, kTasks);  // the dead child's leases are kept
    EXPECT_EQ(info.state, JobState::kRunning);
    EXPECT_EQ(info.duplicates, 0);
  }

  // A restarted coordinator finishes the job: the dead worker's leases expire and are taken again.
  auto store = JobStore::Open(path);
  EXPECT_EQ(store->ExpireLeases(10000.0), kTasks - store->GetJob(job).done);
  for (const auto& l : store->LeaseTasks("last", kTasks, 100.0, 10000.0)) {
    EXPECT_EQ(store->RecordResult(job, l.task_index, l.lease_id, "last", cap_of(l.task_index), 1 + l.task_index % 7,
                                  10001.0),
              ResultOutcome::kAccepted);
  }
  const JobInfo info = store->GetJob(job);
  EXPECT_EQ(info.state, JobState::kDone);
  EXPECT_EQ(info.done, kTasks);
  const auto rows = store->Results(job);
  ASSERT_EQ(static_cast<int>(rows.size()), kTasks);
  for (int i = 0; i < kTasks; ++i) {
    EXPECT_EQ(rows[i].task_index, i);
    EXPECT_EQ(rows[i].cap_kg, cap_of(i));
  }
  store->CheckIntegrity();
}

TEST(JobStore, KillNineWhileCreatingJobsLeavesOnlyWholeJobs) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const int kTasks = 3000;
  JobStore::Open(path);  // the schema, before the fork
  Child child([&](int fd) {
    auto store = JobStore::Open(path);
    for (int i = 0;; ++i) {
      store->CreateJob("spec" + std::to_string(i), Grid(30, kTasks / 30), i);
      Child::Send(fd, i);
    }
  });
  std::vector<int32_t> confirmed;
  for (int i = 0; i < 3; ++i) confirmed.push_back(child.Receive().value());
  // Into the middle of a later job's transaction, most likely.
  std::this_thread::sleep_for(std::chrono::milliseconds(3));
  child.Kill();
  child.Wait();
  for (int32_t n : child.ReceiveAll()) confirmed.push_back(n);

  auto store = JobStore::Open(path);
  store->CheckIntegrity();
  const auto jobs = store->ListJobs();
  ASSERT_GE(jobs.size(), confirmed.size());
  EXPECT_LE(jobs.size(), confirmed.size() + 1);
  for (size_t i = 0; i < jobs.size(); ++i) {
    EXPECT_EQ(jobs[i].id, fmt::format("job-{:04d}", i + 1));
    EXPECT_EQ(jobs[i].spec, "spec" + std::to_string(i));
    EXPECT_EQ(jobs[i].total, kTasks);
    EXPECT_EQ(jobs[i].queued, kTasks) << jobs[i].id;
  }
  // A job cut off by the kill left no trace, not even a used id.
  EXPECT_EQ(store->CreateJob("next", Grid(1, 1), 0.0), fmt::format("job-{:04d}", jobs.size() + 1));
}

TEST(JobStore, AReopenedStoreShowsTheSameStateAndKeepsUnexpiredLeases) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  std::vector<std::string> before;
  std::string results_before;
  int64_t held = 0;
  int64_t last_lease = 0;
  {
    auto store = JobStore::Open(path);
    const std::string a = store->CreateJob("a", Grid(1, 4), 1.0);
    const std::string b = store->CreateJob("b", Grid(1, 2), 2.0);
    store->CreateJob("c", Grid(1, 2), 3.0);
    const auto leases = store->LeaseTasks("w1", 3, 100.0, 10.0);
    store->RecordResult(a, 0, leases[0].lease_id, "w1", 25.0, 2, 11.0);
    store->RecordResult(a, 1, leases[1].lease_id, "w1", 20.0, 3, 12.0);
    store->RecordResult(a, 1, leases[1].lease_id, "w2", 20.0, 3, 13.0);  // a duplicate
    held = leases[2].lease_id;
    last_lease = leases[2].lease_id;
    store->CancelJob(b, 14.0);
    for (const auto& j : store->ListJobs()) before.push_back(Describe(j));
    results_before = Describe(store->Results(a));
  }
  auto store = JobStore::Open(path);
  std::vector<std::string> after;
  for (const auto& j : store->ListJobs()) after.push_back(Describe(j));
  EXPECT_EQ(after, before);
  EXPECT_EQ(Describe(store->Results("job-0001")), results_before);
  // The restart kept w1's lease: its heartbeat still works, and nobody else gets the task.
  EXPECT_TRUE(store->RenewLeases("w1", {held}, 100.0, 50.0).empty());
  const auto next = store->LeaseTasks("w2", 10, 100.0, 50.0);
  EXPECT_EQ(TaskIndices(next), (std::vector<int>{3, 0, 1}));  // job-0001's last task, then job-0003
  EXPECT_GT(next[0].lease_id, last_lease);
  EXPECT_EQ(store->CreateJob("d", Grid(1, 1), 4.0), "job-0004");
}

TEST(JobStore, CancelStopsLeasingEndsLeasesAndKeepsResults) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 5), 0.0);
  const std::string other = store->CreateJob("t", Grid(1, 1), 0.0);
  const auto leases = store->LeaseTasks("w", 3, 100.0, 1.0);
  ASSERT_EQ(leases.size(), 3u);
  store->RecordResult(job, 0, leases[0].lease_id, "w", 10.0, 2, 2.0);
  // The two leases still held are ended and named, for their workers.
  const auto ended = store->CancelJob(job, 3.0);
  ASSERT_EQ(ended.size(), 2u);
  EXPECT_EQ(ended[0].worker, "w");
  std::set<int64_t> ended_ids{ended[0].lease_id, ended[1].lease_id};
  EXPECT_EQ(ended_ids, (std::set<int64_t>{leases[1].lease_id, leases[2].lease_id}));

  JobInfo info = store->GetJob(job);
  EXPECT_EQ(info.state, JobState::kCancelled);
  EXPECT_EQ(info.finished_s, 3.0);
  EXPECT_EQ(info.done, 1);
  EXPECT_EQ(info.leased, 0);
  EXPECT_EQ(info.queued, 4);
  // Its leases are over, and only the other job's task is handed out.
  EXPECT_EQ(store->RenewLeases("w", {leases[1].lease_id}, 100.0, 4.0), (std::vector<int64_t>{leases[1].lease_id}));
  const auto next = store->LeaseTasks("w", 10, 100.0, 4.0);
  ASSERT_EQ(next.size(), 1u);
  EXPECT_EQ(next[0].job_id, other);
  // A late result is still a valid label: kept, and the job stays cancelled.
  EXPECT_EQ(store->RecordResult(job, 1, leases[1].lease_id, "w", 15.0, 2, 5.0), ResultOutcome::kAccepted);
  EXPECT_EQ(store->GetJob(job).state, JobState::kCancelled);
  EXPECT_EQ(store->Results(job).size(), 2u);
  // Cancelling again, or cancelling a done job, changes nothing.
  EXPECT_TRUE(store->CancelJob(job, 6.0).empty());
  EXPECT_EQ(store->GetJob(job).finished_s, 3.0);
  store->RecordResult(other, 0, next[0].lease_id, "w", 5.0, 1, 7.0);
  store->CancelJob(other, 8.0);
  EXPECT_EQ(store->GetJob(other).state, JobState::kDone);
  EXPECT_EQ(store->GetJob(other).finished_s, 7.0);
}

TEST(JobStore, AFailingTaskIsRetriedUpToMaxAttemptsThenFailsTheJobWithItsError) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 2), 0.0);
  // Task 0 errors on every attempt; task 1 is labeled.
  auto l = store->LeaseTasks("w", 2, 100.0, 1.0);
  ASSERT_EQ(l.size(), 2u);
  EXPECT_EQ(store->RecordResult(job, 1, l[1].lease_id, "w", 20.0, 3, 1.5), ResultOutcome::kAccepted);
  EXPECT_EQ(store->RecordFailure(job, 0, l[0].lease_id, "w", "clip file missing", 3, 2.0), FailureOutcome::kRequeued);
  // A second report on that lease is stale: the task moved on.
  EXPECT_EQ(store->RecordFailure(job, 0, l[0].lease_id, "w", "again", 3, 2.1), FailureOutcome::kStale);
  EXPECT_EQ(store->GetJob(job).queued, 1);
  l = store->LeaseTasks("w2", 1, 100.0, 3.0);
  ASSERT_EQ(l.size(), 1u);
  EXPECT_EQ(l[0].attempt, 2);
  // Another worker's report on w2's lease is stale too.
  EXPECT_EQ(store->RecordFailure(job, 0, l[0].lease_id, "w", "not mine", 3, 3.5), FailureOutcome::kStale);
  EXPECT_EQ(store->RecordFailure(job, 0, l[0].lease_id, "w2", "clip file missing", 3, 4.0), FailureOutcome::kRequeued);
  l = store->LeaseTasks("w3", 1, 100.0, 5.0);
  ASSERT_EQ(l.size(), 1u);
  EXPECT_EQ(l[0].attempt, 3);
  EXPECT_EQ(store->RecordFailure(job, 0, l[0].lease_id, "w3", "clip file missing", 3, 6.0), FailureOutcome::kFailed);
  JobInfo info = store->GetJob(job);
  EXPECT_EQ(info.state, JobState::kFailed) << Describe(info);
  EXPECT_EQ(info.failed, 1);
  EXPECT_EQ(info.done, 1);
  EXPECT_EQ(info.queued, 0);
  EXPECT_EQ(info.finished_s, 6.0);
  EXPECT_TRUE(store->LeaseTasks("w", 5, 100.0, 7.0).empty());  // never leased again
  const auto failures = store->Failures(job);
  ASSERT_EQ(failures.size(), 1u);
  EXPECT_EQ(failures[0].task_index, 0);
  EXPECT_EQ(failures[0].attempts, 3);
  EXPECT_TRUE(Contains(failures[0].error, "attempt 3 of 3 on 'w3': clip file missing")) << failures[0].error;
  // A late result for the failed task is a valid label: the job is done after all.
  EXPECT_EQ(store->RecordResult(job, 0, l[0].lease_id, "w3", 5.0, 7, 8.0), ResultOutcome::kAccepted);
  info = store->GetJob(job);
  EXPECT_EQ(info.state, JobState::kDone) << Describe(info);
  EXPECT_EQ(info.failed, 0);
  EXPECT_TRUE(store->Failures(job).empty());
  store->CheckIntegrity();
}

TEST(JobStore, AWorkersErrorKeepsTheTaskFromItUntilItsRetryTimeButNotFromOthers) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 3), 0.0);
  const Lease first = store->LeaseTasks("w1", 1, 100.0, 1.0).at(0);
  ASSERT_EQ(first.task_index, 0);
  EXPECT_EQ(store->RecordFailure(job, 0, first.lease_id, "w1", "mount missing", 5, 2.0), FailureOutcome::kRequeued);
  // w1 asks again at once: task 0 (attempt 1: retry 5 s later) is not its, the next is.
  EXPECT_EQ(TaskIndices(store->LeaseTasks("w1", 1, 100.0, 2.1)), (std::vector<int>{1}));
  // w2 gets task 0 at once.
  const Lease second = store->LeaseTasks("w2", 1, 100.0, 2.2).at(0);
  EXPECT_EQ(second.task_index, 0);
  EXPECT_EQ(second.attempt, 2);
  // w2's error (attempt 2) keeps it from w2 for 10 s; w1's own retry time
  // is now w2's: w1 may have it again.
  EXPECT_EQ(store->RecordFailure(job, 0, second.lease_id, "w2", "mount missing", 5, 3.0), FailureOutcome::kRequeued);
  EXPECT_EQ(TaskIndices(store->LeaseTasks("w2", 5, 100.0, 3.1)), (std::vector<int>{2}));
  EXPECT_TRUE(store->LeaseTasks("w2", 5, 100.0, 12.9).empty());
  const Lease third = store->LeaseTasks("w1", 1, 100.0, 4.0).at(0);
  EXPECT_EQ(third.task_index, 0);
  EXPECT_EQ(third.attempt, 3);
  // w1 fails it again (attempt 3): 15 s for w1; nobody else is asking.
  EXPECT_EQ(store->RecordFailure(job, 0, third.lease_id, "w1", "mount missing", 5, 5.0), FailureOutcome::kRequeued);
  EXPECT_TRUE(store->LeaseTasks("w1", 5, 100.0, 5.0).empty());
  EXPECT_TRUE(store->LeaseTasks("w1", 5, 100.0, 19.9).empty());
  const auto later = store->LeaseTasks("w1", 5, 100.0, 20.0);
  ASSERT_EQ(TaskIndices(later), (std::vector<int>{0}));
  EXPECT_EQ(later[0].attempt, 4);
  // An expired lease (not an error) keeps the task from nobody new.
  EXPECT_EQ(store->ExpireLeases(200.0), 3);
  EXPECT_EQ(TaskIndices(store->LeaseTasks("w3", 5, 100.0, 200.0)), (std::vector<int>{0, 1, 2}));
  store->CheckIntegrity();
}

TEST(JobStore, AResultIsTakenOnlyFromAWorkerTheTaskWasLeasedToUnderThatLease) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 3), 0.0);
  const auto leases = store->LeaseTasks("w", 2, 10.0, 0.0);
  ASSERT_EQ(leases.size(), 2u);
  // Nobody leased "liar" anything; "w" did not hold task 2, nor task 0 under task 1's lease.
  EXPECT_EQ(store->RecordResult(job, 0, leases[0].lease_id, "liar", 30.0, 1, 1.0), ResultOutcome::kNotLeased);
  EXPECT_EQ(store->RecordResult(job, 2, leases[0].lease_id, "w", 30.0, 1, 1.0), ResultOutcome::kNotLeased);
  EXPECT_EQ(store->RecordResult(job, 0, leases[1].lease_id, "w", 30.0, 1, 1.0), ResultOutcome::kNotLeased);
  EXPECT_EQ(store->RecordResult(job, 0, 424242, "w", 30.0, 1, 1.0), ResultOutcome::kNotLeased);
  EXPECT_EQ(store->RecordResult("job-9999", 0, leases[0].lease_id, "w", 30.0, 1, 1.0), ResultOutcome::kUnknownTask);
  EXPECT_TRUE(store->Results(job).empty());
  EXPECT_EQ(store->GetJob(job).duplicates, 0);
  // The raced lease: w's lease on task 0 expires and w2 takes it over; w's
  // late result is still a real holder's, and stands if it comes first.
  EXPECT_EQ(store->ExpireLeases(20.0), 2);
  const auto takeover = store->LeaseTasks("w2", 1, 10.0, 20.0);
  ASSERT_EQ(TaskIndices(takeover), (std::vector<int>{0}));
  EXPECT_EQ(store->RecordResult(job, 0, leases[0].lease_id, "w", 30.0, 1, 21.0), ResultOutcome::kAccepted);
  EXPECT_EQ(store->RecordResult(job, 0, takeover[0].lease_id, "w2", 30.0, 1, 22.0), ResultOutcome::kDuplicate);
  // A liar's claim on a done task is refused, not counted as a duplicate.
  EXPECT_EQ(store->RecordResult(job, 0, takeover[0].lease_id, "liar", 30.0, 1, 23.0), ResultOutcome::kNotLeased);
  EXPECT_EQ(store->GetJob(job).duplicates, 1);
  const auto rows = store->Results(job);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].worker, "w");
  store->CheckIntegrity();
}

TEST(JobStore, ATaskWhoseLeasesKeepExpiringFailsAtMaxAttempts) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 1), 0.0);
  ASSERT_EQ(store->LeaseTasks("w", 1, 1.0, 0.0).size(), 1u);
  EXPECT_EQ(store->ExpireLeases(2.0, 2), 1);
  EXPECT_EQ(store->GetJob(job).queued, 1);
  ASSERT_EQ(store->LeaseTasks("w", 1, 1.0, 3.0).size(), 1u);
  EXPECT_EQ(store->ExpireLeases(5.0, 2), 1);
  const JobInfo info = store->GetJob(job);
  EXPECT_EQ(info.state, JobState::kFailed) << Describe(info);
  EXPECT_EQ(info.failed, 1);
  const auto failures = store->Failures(job);
  ASSERT_EQ(failures.size(), 1u);
  EXPECT_TRUE(Contains(failures[0].error, "lease expired on attempt 2 of 2")) << failures[0].error;
  // Without a limit (0) expiry only requeues.
  const std::string other = store->CreateJob("t", Grid(1, 1), 6.0);
  for (int i = 0; i < 5; ++i) {
    ASSERT_EQ(store->LeaseTasks("w", 1, 1.0, 10.0 * i + 7).size(), 1u);
    EXPECT_EQ(store->ExpireLeases(10.0 * i + 9), 1);
  }
  EXPECT_EQ(store->GetJob(other).queued, 1);
  EXPECT_EQ(store->GetJob(other).failed, 0);
}

TEST(JobStore, StatsCountResultsRolloutsAndRecentOnes) {
  testing::TempDir tmp;
  auto store = JobStore::Open(tmp.File("jobs.db"));
  const std::string job = store->CreateJob("s", Grid(1, 3), 0.0);
  const auto l = store->LeaseTasks("w", 3, 100.0, 0.0);
  store->RecordResult(job, 0, l[0].lease_id, "w", 30.0, 1, 10.0);
  store->RecordResult(job, 1, l[1].lease_id, "w", 25.0, 2, 20.0);
  store->RecordResult(job, 2, l[2].lease_id, "w", 0.0, 7, 30.0);
  const ResultStats s = store->Stats(job, 15.0);
  EXPECT_EQ(s.results, 3);
  EXPECT_EQ(s.rollouts, 10);
  EXPECT_EQ(s.recent, 2);
  EXPECT_EQ(s.first_recent_s, 20.0);
  EXPECT_EQ(store->Stats("job-9999", 0.0).results, 0);
}

// The version 1 layout, as the first release wrote it.
constexpr const char* kSchemaV1 = R"sql(
-- schema_version: the layout below; next_job, next_lease: id counters, never reused.
CREATE TABLE meta (
  key TEXT PRIMARY KEY,
  value INTEGER NOT NULL);
CREATE TABLE jobs (
  id TEXT PRIMARY KEY,
  seq INTEGER NOT NULL UNIQUE,
  spec BLOB NOT NULL,
  state TEXT NOT NULL CHECK (state IN ('queued', 'running', 'done', 'cancelled')),
  created_at REAL NOT NULL,
  finished_at REAL,
  total_tasks INTEGER NOT NULL,
  duplicate_results INTEGER NOT NULL DEFAULT 0);
CREATE TABLE tasks (
  job_id TEXT NOT NULL REFERENCES jobs (id),
  task_index INTEGER NOT NULL,
  motion_index INTEGER NOT NULL,
  motion_name TEXT NOT NULL,
  window_index INTEGER NOT NULL,
  state TEXT NOT NULL CHECK (state IN ('queued', 'leased', 'done')),
  lease_id INTEGER,
  lease_worker TEXT,
  lease_expires_at REAL,
  attempts INTEGER NOT NULL DEFAULT 0,
  PRIMARY KEY (job_id, task_index));
-- LeaseTasks: a job's queued tasks in order; GetJob: counts per state.
CREATE INDEX tasks_by_state ON tasks (job_id, state, task_index);
CREATE INDEX tasks_by_expiry ON tasks (lease_expires_at) WHERE state = 'leased';
CREATE UNIQUE INDEX tasks_by_lease ON tasks (lease_id) WHERE lease_id IS NOT NULL;
CREATE TABLE results (
  job_id TEXT NOT NULL,
  task_index INTEGER NOT NULL,
  cap_kg REAL NOT NULL,
  rollouts INTEGER NOT NULL,
  worker TEXT NOT NULL,
  lease_id INTEGER NOT NULL,
  finished_at REAL NOT NULL,
  PRIMARY KEY (job_id, task_index),
  FOREIGN KEY (job_id, task_index) REFERENCES tasks (job_id, task_index));
INSERT INTO meta (key, value) VALUES ('next_job', 1), ('next_lease', 1);
)sql";

TEST(JobStore, AVersionOneStoreIsMigratedKeepingEveryJobLeaseAndResult) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  RawExec(path, kSchemaV1);
  RawExec(path,
          "INSERT INTO meta (key, value) VALUES ('schema_version', 1); PRAGMA application_id = 1214604916;"
          "INSERT INTO jobs (id, seq, spec, state, created_at, total_tasks, duplicate_results) "
          "VALUES ('job-0001', 1, x'0102', 'running', 1.0, 3, 4);"
          "UPDATE meta SET value = 2 WHERE key = 'next_job'; UPDATE meta SET value = 9 WHERE key = 'next_lease';"
          "INSERT INTO tasks (job_id, task_index, motion_index, motion_name, window_index, state, lease_id, "
          "lease_worker, lease_expires_at, attempts) VALUES "
          "('job-0001', 0, 0, 'walk', 0, 'done', 5, NULL, NULL, 1),"
          "('job-0001', 1, 0, 'walk', 1, 'leased', 8, 'w', 1000.0, 2),"
          "('job-0001', 2, 1, 'run', 0, 'queued', NULL, NULL, NULL, 0);"
          "INSERT INTO results VALUES ('job-0001', 0, 25.0, 2, 'w', 5, 3.0);");
  auto store = JobStore::Open(path);
  EXPECT_EQ(RawInt(path, "SELECT value FROM meta WHERE key = 'schema_version'"), JobStore::kSchemaVersion);
  EXPECT_EQ(store->opened_as(), JobStore::OpenedAs::kMigrated);
  JobInfo info = store->GetJob("job-0001");
  EXPECT_EQ(info.state, JobState::kRunning);
  EXPECT_EQ(info.done, 1);
  EXPECT_EQ(info.leased, 1);
  EXPECT_EQ(info.queued, 1);
  EXPECT_EQ(info.duplicates, 4);
  EXPECT_EQ(info.spec, std::string("\x01\x02", 2));
  const auto rows = store->Results("job-0001");
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0].cap_kg, 25.0);
  // The lease log knows the leases v1 held: w's current lease and the done task's.
  EXPECT_EQ(RawInt(path, "SELECT count(*) FROM lease_log"), 2);
  EXPECT_EQ(RawInt(path, "SELECT count(*) FROM lease_log WHERE lease_id = 5 AND task_index = 0 AND worker = 'w'"), 1);
  EXPECT_EQ(RawInt(path, "SELECT count(*) FROM lease_log WHERE lease_id = 8 AND task_index = 1 AND worker = 'w'"), 1);
  // The unexpired lease is still w's, and the counters go on.
  EXPECT_TRUE(store->RenewLeases("w", {8}, 10.0, 100.0).empty());
  const auto l = store->LeaseTasks("w2", 1, 10.0, 100.0);
  ASSERT_EQ(l.size(), 1u);
  EXPECT_EQ(l[0].lease_id, 9);
  // The new states work on the migrated tables.
  EXPECT_EQ(store->RecordFailure("job-0001", 2, 9, "w2", "boom", 1, 101.0), FailureOutcome::kFailed);
  EXPECT_EQ(store->GetJob("job-0001").failed, 1);
  EXPECT_EQ(store->CreateJob("s", Grid(1, 1), 102.0), "job-0002");
  store->CheckIntegrity();
  // w's result on its migrated lease is a real holder's; a liar's is not.
  EXPECT_EQ(store->RecordResult("job-0001", 1, 8, "liar", 25.0, 2, 103.0), ResultOutcome::kNotLeased);
  EXPECT_EQ(store->RecordResult("job-0001", 1, 8, "w", 25.0, 2, 103.0), ResultOutcome::kAccepted);
  // Reopening a migrated store is a plain open.
  store.reset();
  store = JobStore::Open(path);
  EXPECT_EQ(store->GetJob("job-0001").failed, 1);
}

// A submit key (the client's idempotency key) makes one job: the same key
// again returns it and stores nothing, across a reopen too; the same key
// with another spec or task list is refused naming the key and its job; no
// key, or another key, makes a new job.
TEST(JobStore, ASubmitKeyMakesOneJobAndTheSameKeyForAnotherJobIsRefused) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  auto store = JobStore::Open(path);
  bool existing = true;
  EXPECT_EQ(store->CreateJob("spec", Grid(2, 2), 1.0, "key-1", &existing), "job-0001");
  EXPECT_FALSE(existing);
  EXPECT_EQ(store->CreateJob("spec", Grid(2, 2), 2.0, "key-1", &existing), "job-0001");
  EXPECT_TRUE(existing);
  store.reset();
  store = JobStore::Open(path);  // a restarted coordinator
  EXPECT_EQ(store->CreateJob("spec", Grid(2, 2), 3.0, "key-1", &existing), "job-0001");
  EXPECT_TRUE(existing);
  EXPECT_EQ(store->GetJob("job-0001").created_s, 1.0);
  EXPECT_EQ(RawInt(path, "SELECT count(*) FROM tasks"), 4);
  for (const auto& [spec, tasks] : {std::make_pair(std::string("other spec"), Grid(2, 2)),
                                    std::make_pair(std::string("spec"), Grid(1, 4)),
                                    std::make_pair(std::string("spec"), Grid(2, 1))}) {
    const std::string error = ErrorOf([&] { store->CreateJob(spec, tasks, 4.0, "key-1"); });
    EXPECT_TRUE(Contains(error, "submit key 'key-1' already made job job-0001")) << error;
    EXPECT_TRUE(Contains(error, path)) << error;
  }
  EXPECT_EQ(store->CreateJob("spec", Grid(2, 2), 5.0, "key-2", &existing), "job-0002");
  EXPECT_FALSE(existing);
  EXPECT_EQ(store->CreateJob("spec", Grid(2, 2), 6.0), "job-0003");
  EXPECT_EQ(store->CreateJob("spec", Grid(2, 2), 7.0), "job-0004");
  EXPECT_EQ(store->ListJobs().size(), 4u);
  EXPECT_EQ(RawInt(path, "SELECT count(*) FROM jobs WHERE submit_key IS NULL"), 2);
  store->CheckIntegrity();
}

// The store a concurrent-open round starts from.
enum class StartingStore { kNew, kVersion1, kVersion1Wal, kVersion2, kCurrent };

const char* StartingStoreName(StartingStore start) {
  switch (start) {
    case StartingStore::kNew:
      return "new";
    case StartingStore::kVersion1:
      return "v1 (rollback journal)";
    case StartingStore::kVersion1Wal:
      return "v1 (WAL)";
    case StartingStore::kVersion2:
      return "v2";
    case StartingStore::kCurrent:
      return "current";
  }
  return "?";
}

// Writes `path` as `start` describes: nothing; a version 1 store with one
// leased task, in the rollback journal (a file the switch to WAL has not
// reached: the case that raced) or in WAL (as v1 code left its stores); or
// a current store with one job.
// A current store back in the version 2 layout (no submit keys).
void DowngradeToVersion2(const std::string& path) {
  RawExec(path,
          "DROP INDEX jobs_by_submit_key; ALTER TABLE jobs DROP COLUMN submit_key;"
          "UPDATE meta SET value = 2 WHERE key = 'schema_version';");
}

void WriteStartingStore(const std::string& path, StartingStore start) {
  if (start == StartingStore::kNew) return;
  if (start == StartingStore::kCurrent || start == StartingStore::kVersion2) {
    JobStore::Open(path)->CreateJob("s", Grid(1, 1), 1.0);
    if (start == StartingStore::kVersion2) DowngradeToVersion2(path);
    return;
  }
  if (start == StartingStore::kVersion1Wal) RawExec(path, "PRAGMA journal_mode = WAL");
  RawExec(path, kSchemaV1);
  RawExec(path,
          "INSERT INTO meta (key, value) VALUES ('schema_version', 1); PRAGMA application_id = 1214604916;"
          "INSERT INTO jobs (id, seq, spec, state, created_at, total_tasks) VALUES ('job-0001', 1, x'01', "
          "'running', 1.0, 1); UPDATE meta SET value = 2 WHERE key = 'next_job';"
          "INSERT INTO tasks (job_id, task_index, motion_index, motion_name, window_index, state, lease_id, "
          "lease_worker, lease_expires_at, attempts) VALUES ('job-0001', 0, 0, 'walk', 0, 'leased', 1, 'w', "
          "1000.0, 1); UPDATE meta SET value = 2 WHERE key = 'next_lease';");
}

// kProcesses processes open one store at the same moment, kRounds times, for
// each starting store. Every open succeeds; exactly one process creates (a
// new file) or migrates (a v1 file) it, and the file ends current, in WAL,
// with its job intact. The switch to WAL is the step that raced: SQLite
// returns SQLITE_BUSY there at once, without the busy handler.
TEST(JobStore, ManyProcessesOpeningOneStoreAtOnceAllSucceedAndCreateOrMigrateItOnce) {
  constexpr int kProcesses = 8;
  constexpr int kRounds = 50;
  for (StartingStore start : {StartingStore::kNew, StartingStore::kVersion1, StartingStore::kVersion1Wal,
                              StartingStore::kVersion2, StartingStore::kCurrent}) {
    const bool v1 = start == StartingStore::kVersion1 || start == StartingStore::kVersion1Wal;
    const bool old_version = v1 || start == StartingStore::kVersion2;
    for (int round = 0; round < kRounds; ++round) {
      SCOPED_TRACE(fmt::format("{} store, round {}", StartingStoreName(start), round));
      testing::TempDir tmp;
      const std::string path = tmp.File("jobs.db");
      WriteStartingStore(path, start);
      // Every child waits at a pipe, then all open together.
      int go[2];
      ASSERT_EQ(pipe(go), 0);
      std::vector<std::unique_ptr<Child>> children;
      for (int c = 0; c < kProcesses; ++c) {
        children.push_back(std::make_unique<Child>([&](int fd) {
          close(go[1]);
          char byte;
          HEFT_CHECK(read(go[0], &byte, 1) == 0);
          auto store = JobStore::Open(path);
          Child::Send(fd, static_cast<int32_t>(store->opened_as()));
          Child::Send(fd, static_cast<int32_t>(store->ListJobs().size()));
        }));
      }
      close(go[0]);
      close(go[1]);  // releases them all
      std::map<JobStore::OpenedAs, int> outcomes;
      const int32_t jobs = start == StartingStore::kNew ? 0 : 1;
      for (auto& child : children) {
        const std::vector<int32_t> got = child->ReceiveAll();
        const int status = child->Wait();
        ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "a child failed to open: status " << status;
        ASSERT_EQ(got.size(), 2u);
        ++outcomes[static_cast<JobStore::OpenedAs>(got[0])];
        EXPECT_EQ(got[1], jobs);
      }
      const int created = outcomes[JobStore::OpenedAs::kCreated];
      const int migrated = outcomes[JobStore::OpenedAs::kMigrated];
      EXPECT_EQ(created, start == StartingStore::kNew ? 1 : 0);
      EXPECT_EQ(migrated, old_version ? 1 : 0);
      EXPECT_EQ(outcomes[JobStore::OpenedAs::kExisting], kProcesses - created - migrated);
      EXPECT_EQ(RawInt(path, "SELECT value FROM meta WHERE key = 'schema_version'"), JobStore::kSchemaVersion);
      EXPECT_EQ(RawText(path, "PRAGMA journal_mode"), "wal");
      auto store = JobStore::Open(path);
      EXPECT_EQ(store->opened_as(), JobStore::OpenedAs::kExisting);
      if (v1) {
        EXPECT_EQ(RawInt(path, "SELECT count(*) FROM lease_log"), 1);
        EXPECT_EQ(store->GetJob("job-0001").leased, 1);
      }
      store->CheckIntegrity();
      if (HasFailure()) return;  // one failing round says it all
    }
  }
}

// The busy hint names the 10 s timeout only when the open really waited it
// out: here another connection holds the exclusive lock throughout.
TEST(JobStore, AStoreLockedForLongerThanTheBusyTimeoutFailsToOpenNamingTheWait) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  WriteStartingStore(path, StartingStore::kVersion1);
  sqlite3* holder = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &holder), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(holder, "BEGIN EXCLUSIVE", nullptr, nullptr, nullptr), SQLITE_OK);
  const auto start = std::chrono::steady_clock::now();
  try {
    JobStore::Open(path);
    ADD_FAILURE() << "opened a store another connection holds exclusively";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(path), std::string::npos) << what;
    EXPECT_NE(what.find("database is locked"), std::string::npos) << what;
    EXPECT_NE(what.find("longer than the 10 s busy timeout"), std::string::npos) << what;
  }
  // A lower bound only: the open gave up no earlier than the timeout.
  EXPECT_GE(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(9000));
  sqlite3_exec(holder, "ROLLBACK", nullptr, nullptr, nullptr);
  sqlite3_close(holder);
  EXPECT_EQ(RawInt(path, "SELECT value FROM meta WHERE key = 'schema_version'"), 1);  // left as it was
}

// The path that raced, waited out: another connection writes a v1 store in
// the rollback journal (RESERVED held), so Open's reads succeed but its
// switch to WAL fails at once each try, without SQLite's busy handler. Open
// retries for the busy timeout, then fails naming the switch and the wait;
// the file is left as it was. (Before the retry the open failed ~0 ms in.)
TEST(JobStore, ASwitchToWalBlockedForLongerThanTheBusyTimeoutIsRetriedThenNamed) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  WriteStartingStore(path, StartingStore::kVersion1);
  sqlite3* holder = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &holder), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(holder, "BEGIN IMMEDIATE; UPDATE meta SET value = value WHERE key = 'next_job'", nullptr,
                         nullptr, nullptr),
            SQLITE_OK);
  const auto start = std::chrono::steady_clock::now();
  const std::string what = ErrorOf([&] { JobStore::Open(path); });
  EXPECT_NE(what.find(path), std::string::npos) << what;
  EXPECT_NE(what.find("switching to WAL journaling: database is locked"), std::string::npos) << what;
  EXPECT_NE(what.find("longer than the 10 s busy timeout"), std::string::npos) << what;
  // A lower bound only: it retried until the timeout.
  EXPECT_GE(std::chrono::steady_clock::now() - start, std::chrono::milliseconds(9000));
  sqlite3_exec(holder, "ROLLBACK", nullptr, nullptr, nullptr);
  sqlite3_close(holder);
  EXPECT_EQ(RawInt(path, "SELECT value FROM meta WHERE key = 'schema_version'"), 1);  // left as it was
  EXPECT_EQ(RawText(path, "PRAGMA journal_mode"), "delete");
  // Once the writer is gone the same file opens and migrates.
  EXPECT_EQ(JobStore::Open(path)->opened_as(), JobStore::OpenedAs::kMigrated);
}

// A store with one job and two results, for the bad-input tests to check against.
struct Stocked {
  std::string job;
  std::string results;
};
Stocked Stock(const std::string& path) {
  auto store = JobStore::Open(path);
  Stocked s;
  s.job = store->CreateJob("spec", Grid(1, 3), 1.0);
  const auto leases = store->LeaseTasks("w", 3, 100.0, 1.0);
  store->RecordResult(s.job, 0, leases[0].lease_id, "w", 30.0, 1, 2.0);
  store->RecordResult(s.job, 1, leases[1].lease_id, "w", 25.0, 2, 3.0);
  s.results = Describe(store->Results(s.job));
  return s;
}

TEST(JobStore, OpeningANonSqliteFileFailsNamingThePathAndLeavesItUntouched) {
  testing::TempDir tmp;
  const std::string path = tmp.File("notes.txt");
  std::string text;
  for (int i = 0; i < 200; ++i) text += "these are my notes, not a job store\n";
  std::ofstream(path) << text;
  const std::string error = ErrorOf([&] { JobStore::Open(path); });
  EXPECT_TRUE(Contains(error, path)) << error;
  EXPECT_TRUE(Contains(error, "not an SQLite database")) << error;
  EXPECT_EQ(ReadBytes(path), text);
}

TEST(JobStore, OpeningAnotherProgramsSqliteDatabaseFailsAndLeavesItUntouched) {
  testing::TempDir tmp;
  const std::string path = tmp.File("other.db");
  RawExec(path, "CREATE TABLE people (name TEXT); INSERT INTO people VALUES ('ada');");
  const std::string error = ErrorOf([&] { JobStore::Open(path); });
  EXPECT_TRUE(Contains(error, path)) << error;
  EXPECT_TRUE(Contains(error, "not a labeler job store")) << error;
  EXPECT_EQ(RawInt(path, "SELECT count(*) FROM people"), 1);
  EXPECT_EQ(RawInt(path, "SELECT count(*) FROM sqlite_master"), 1);  // no tables of ours added
}

// A version 2 store (before submit keys) gains the column and its index in
// place; its jobs keep everything and take keys from then on.
TEST(JobStore, AVersionTwoStoreIsMigratedInPlaceToSubmitKeys) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const Stocked stocked = Stock(path);
  DowngradeToVersion2(path);
  auto store = JobStore::Open(path);
  EXPECT_EQ(store->opened_as(), JobStore::OpenedAs::kMigrated);
  EXPECT_EQ(RawInt(path, "SELECT value FROM meta WHERE key = 'schema_version'"), JobStore::kSchemaVersion);
  EXPECT_EQ(Describe(store->Results(stocked.job)), stocked.results);
  const size_t jobs = store->ListJobs().size();
  const std::string job = store->CreateJob("s", Grid(1, 1), 9.0, "after-migration");
  EXPECT_EQ(store->CreateJob("s", Grid(1, 1), 10.0, "after-migration"), job);
  EXPECT_EQ(store->ListJobs().size(), jobs + 1);
  store->CheckIntegrity();
  store.reset();
  EXPECT_EQ(JobStore::Open(path)->opened_as(), JobStore::OpenedAs::kExisting);
}

// The jobs table and its indexes as a store holds them: every column
// (name, type, not-null, default, key) and every index (name, unique,
// partial, columns).
std::string JobsLayout(const std::string& path) {
  std::string layout;
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  auto rows = [&](const std::string& sql) {
    sqlite3_stmt* st = nullptr;
    EXPECT_EQ(sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr), SQLITE_OK) << sql;
    std::vector<std::vector<std::string>> out;
    while (sqlite3_step(st) == SQLITE_ROW) {
      std::vector<std::string> row;
      for (int c = 0; c < sqlite3_column_count(st); ++c) {
        const unsigned char* t = sqlite3_column_text(st, c);
        row.push_back(t == nullptr ? "NULL" : reinterpret_cast<const char*>(t));
      }
      out.push_back(row);
    }
    sqlite3_finalize(st);
    return out;
  };
  for (const auto& r : rows("PRAGMA table_info(jobs)")) layout += fmt::format("col {} {} {} {} {}\n", r[1], r[2], r[3], r[4], r[5]);
  for (const auto& r : rows("SELECT name, \"unique\", partial FROM pragma_index_list('jobs') ORDER BY name")) {
    layout += fmt::format("index {} unique={} partial={}:", r[0], r[1], r[2]);
    for (const auto& c : rows("SELECT name FROM pragma_index_info('" + r[0] + "')")) layout += " " + c[0];
    layout += "\n";
  }
  sqlite3_close(db);
  return layout;
}

// A new store, one migrated from version 1 and one from version 2 have the
// same jobs layout, and each refuses a second job under one submit key at
// the SQLite level too (the unique index, not only CreateJob's check).
TEST(JobStore, EveryPathToTheCurrentSchemaHasTheSubmitKeyColumnAndItsUniqueIndex) {
  testing::TempDir tmp;
  std::map<std::string, std::string> layouts;
  for (StartingStore start : {StartingStore::kNew, StartingStore::kVersion1, StartingStore::kVersion2}) {
    const std::string path = tmp.File(std::string(StartingStoreName(start)).substr(0, 2) + ".db");
    WriteStartingStore(path, start);
    JobStore::Open(path)->CreateJob("keyed", Grid(1, 1), 5.0, "one-key");
    layouts[StartingStoreName(start)] = JobsLayout(path);
    const std::string error =
        RawExecError(path, "INSERT INTO jobs (id, seq, spec, state, created_at, total_tasks, submit_key) "
                           "VALUES ('job-9999', 9999, x'00', 'queued', 1.0, 1, 'one-key')");
    EXPECT_TRUE(Contains(error, "UNIQUE")) << StartingStoreName(start) << ": '" << error << "'";
  }
  EXPECT_NE(layouts["new"].find("col submit_key TEXT 0 NULL 0"), std::string::npos) << layouts["new"];
  EXPECT_NE(layouts["new"].find("index jobs_by_submit_key unique=1 partial=1: submit_key"), std::string::npos)
      << layouts["new"];
  EXPECT_EQ(layouts["v1 (rollback journal)"], layouts["new"]);
  EXPECT_EQ(layouts["v2"], layouts["new"]);
}

TEST(JobStore, OpeningANewerSchemaFailsAndKeepsEverythingStored) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const Stocked stocked = Stock(path);
  RawExec(path, "UPDATE meta SET value = 7 WHERE key = 'schema_version'");
  const std::string error = ErrorOf([&] { JobStore::Open(path); });
  EXPECT_TRUE(Contains(error, path)) << error;
  EXPECT_TRUE(Contains(error, "schema_version 7 is newer than this build's 3")) << error;
  EXPECT_EQ(RawInt(path, "SELECT value FROM meta WHERE key = 'schema_version'"), 7);
  // Put back, the store reads as before: the failed open lost nothing.
  RawExec(path, "UPDATE meta SET value = 3 WHERE key = 'schema_version'");
  auto store = JobStore::Open(path);
  EXPECT_EQ(Describe(store->Results(stocked.job)), stocked.results);
  store->CheckIntegrity();
}

TEST(JobStore, OpeningACorruptStoreFailsNamingThePath) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  Stock(path);
  ASSERT_FALSE(fs::exists(path + "-wal"));  // checkpointed on close: every byte is in the file
  const std::string good = ReadBytes(path);
  const int64_t page = RawInt(path, "PRAGMA page_size");
  ASSERT_GE(good.size(), static_cast<size_t>(3 * page));

  // A wrecked header: not recognisable as SQLite at all.
  std::string bad = good;
  bad.replace(0, 16, "garbage garbage!");
  std::ofstream(tmp.File("header.db"), std::ios::binary) << bad;
  std::string error = ErrorOf([&] { JobStore::Open(tmp.File("header.db")); });
  EXPECT_TRUE(Contains(error, tmp.File("header.db"))) << error;
  EXPECT_TRUE(Contains(error, "not an SQLite database")) << error;

  // Every page but the first overwritten: the open or the first read fails.
  bad = good;
  std::fill(bad.begin() + page, bad.end(), '\xa5');
  std::ofstream(tmp.File("pages.db"), std::ios::binary) << bad;
  error = ErrorOf([&] {
    auto store = JobStore::Open(tmp.File("pages.db"));
    store->CheckIntegrity();
  });
  EXPECT_TRUE(Contains(error, tmp.File("pages.db"))) << error;
}

TEST(JobStore, OpeningInAMissingDirectoryFailsNamingThePath) {
  testing::TempDir tmp;
  const std::string path = tmp.File("no/such/dir/jobs.db");
  const std::string error = ErrorOf([&] { JobStore::Open(path); });
  EXPECT_TRUE(Contains(error, path)) << error;
}

TEST(JobStore, UnknownJobIdsAreErrorsNamingTheIdAndLoseNothing) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const Stocked stocked = Stock(path);
  auto store = JobStore::Open(path);
  for (const auto& call : std::vector<std::function<void()>>{[&] { store->GetJob("job-9999"); },
                                                             [&] { store->CancelJob("job-9999", 5.0); },
                                                             [&] { store->Results("job-9999"); }}) {
    const std::string error = ErrorOf(call);
    EXPECT_TRUE(Contains(error, path)) << error;
    EXPECT_TRUE(Contains(error, "job id 'job-9999': no such job")) << error;
  }
  // A worker reporting a task nobody has: rejected, not stored, not counted.
  EXPECT_EQ(store->RecordResult("job-9999", 0, 1, "w", 5.0, 1, 5.0), ResultOutcome::kUnknownTask);
  EXPECT_EQ(store->RecordResult(stocked.job, 3, 1, "w", 5.0, 1, 5.0), ResultOutcome::kUnknownTask);
  EXPECT_EQ(store->RecordResult(stocked.job, -1, 1, "w", 5.0, 1, 5.0), ResultOutcome::kUnknownTask);
  EXPECT_EQ(store->GetJob(stocked.job).duplicates, 0);
  EXPECT_EQ(store->ListJobs().size(), 1u);
  EXPECT_EQ(Describe(store->Results(stocked.job)), stocked.results);
}

TEST(JobStore, BadTasksAreRejectedNamingTheFieldBeforeAnythingIsStored) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const Stocked stocked = Stock(path);
  auto store = JobStore::Open(path);
  auto with = [](const std::function<void(std::vector<TaskSpec>&)>& edit) {
    auto tasks = Grid(2, 2);
    edit(tasks);
    return tasks;
  };
  const std::vector<std::pair<std::vector<TaskSpec>, std::string>> cases = {
      {{}, "tasks: empty"},
      {with([](auto& t) { t[2].window = -1; }), "tasks[2].window -1: must be >= 0"},
      {with([](auto& t) { t[1].motion_index = -3; }), "tasks[1].motion_index -3: must be >= 0"},
      {with([](auto& t) { t[3].motion_name.clear(); }), "tasks[3].motion_name: empty"},
      {with([](auto& t) { t[3].window = 0; }), "tasks[3]: motion 1 ('clip_1') window 0 is already an earlier task"},
  };
  for (const auto& [tasks, expected] : cases) {
    const std::string error = ErrorOf([&] { store->CreateJob("s", tasks, 9.0); });
    EXPECT_TRUE(Contains(error, path)) << error;
    EXPECT_TRUE(Contains(error, expected)) << error;
  }
  EXPECT_EQ(store->ListJobs().size(), 1u);
  EXPECT_EQ(Describe(store->Results(stocked.job)), stocked.results);
  EXPECT_EQ(store->CreateJob("s", Grid(1, 1), 9.0), "job-0002");  // no id was spent
}

TEST(JobStore, BadResultsAndLeaseArgumentsAreRejectedNamingTheFieldAndStoringNothing) {
  testing::TempDir tmp;
  const std::string path = tmp.File("jobs.db");
  const Stocked stocked = Stock(path);
  auto store = JobStore::Open(path);
  const std::vector<std::pair<std::function<void()>, std::string>> cases = {
      {[&] { store->RecordResult(stocked.job, 2, 3, "w", std::nan(""), 1, 5.0); }, "task 2: cap_kg nan"},
      {[&] { store->RecordResult(stocked.job, 2, 3, "w", -5.0, 1, 5.0); }, "task 2: cap_kg -5: must be"},
      {[&] { store->RecordResult(stocked.job, 2, 3, "w", 5.0, 0, 5.0); }, "task 2: rollouts 0: must be >= 1"},
      {[&] { store->RecordResult(stocked.job, 2, 3, "", 5.0, 1, 5.0); }, "task 2: worker: empty"},
      {[&] { store->LeaseTasks("", 1, 10.0, 5.0); }, "worker_id: empty"},
      {[&] { store->LeaseTasks("w", 0, 10.0, 5.0); }, "max_tasks 0: must be >= 1"},
      {[&] { store->LeaseTasks("w", 1, -1.0, 5.0); }, "lease_s -1: must be positive"},
      {[&] { store->RenewLeases("w", {3}, 0.0, 5.0); }, "lease_s 0: must be positive"},
  };
  for (const auto& [call, expected] : cases) {
    const std::string error = ErrorOf(call);
    EXPECT_TRUE(Contains(error, path)) << error;
    EXPECT_TRUE(Contains(error, expected)) << error;
  }
  const JobInfo info = store->GetJob(stocked.job);
  EXPECT_EQ(info.done, 2);
  EXPECT_EQ(info.leased, 1);
  EXPECT_EQ(info.state, JobState::kRunning);
  EXPECT_EQ(Describe(store->Results(stocked.job)), stocked.results);
}

}  // namespace
}  // namespace heft::labeler
