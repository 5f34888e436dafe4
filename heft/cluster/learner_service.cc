#include "heft/cluster/learner_service.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <filesystem>
#include <thread>

#include "heft/cluster/param_client.h"
#include "heft/cluster/trajectory_chunk.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/tensorboard_writer.h"
#include "heft/rl/trainer.h"
#include "heft/sim/observation_layout.h"
#include "heft/sim/rewards.h"
#include "heft/transport/topics.h"

namespace heft::cluster {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using config::TrainConfig;
double Seconds(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double>(b - a).count(); }

// "field teacher_obs: 12 bytes, ..." -> "teacher_obs" (the counter key).
std::string ReasonKey(const std::string& why) {
  std::string key = why.substr(0, why.find(':'));
  if (key.rfind("field ", 0) == 0) key = key.substr(6);
  return key;
}

}  // namespace

struct LearnerService::Impl {
  Impl(transport::Bus& b, transport::Bus& data, const LoadedClusterConfig& c, std::string learner_id)
      : bus(b), data_bus(data), config(c), identity(std::move(learner_id), Heartbeat::LEARNER), params(b, identity.id()) {
    log = GetLogger("learner");
    if (config.train.has_validation()) {
      ThrowError("{}: field validation: the cluster learner does not validate checkpoints (heft train does); remove "
                 "it, and validate a phase's checkpoints with heft train or heft eval",
                 config.path);
    }
    const auto& ec = config.train.env_config();
    robot = RobotModel::Load(ec.robot());
    layouts = BuildObsLayouts(ec, robot->num_joints(), robot->num_keypoints());
    schema = MakeChunkSchema(ec, *robot, layouts, config.train.ppo().rollout_length(), config.worker_envs);
    columns = config.worker_envs * config.chunks_per_update;
    learner = std::make_unique<RmaLearner>(config.train.network(), config.train.ppo(), schema.dims, columns,
                                           config.train.seed(), config.train.torch_threads());
    counters.lag_histogram.assign(config.cluster.learner().lag_histogram_bins(), 0);
    chunk_reader = data_bus.CreateReader(transport::kTrajectoryTopic, transport::TrajectoryQos());
    status_reader = bus.CreateReader(transport::kStatusTopic, transport::StatusQos());
    status_writer = bus.CreateWriter(transport::kStatusTopic, transport::StatusQos());
    ckpt_dir = (fs::path(config.run_dir) / "checkpoints").string();
    queue_capacity = config.cluster.learner().receive_queue_chunks() > 0 ? config.cluster.learner().receive_queue_chunks()
                                                                        : config.chunks_per_update;
    receiver = std::thread([this] { ReceiveLoop(); });
  }
  ~Impl() { StopReceiver(); }

  // ---- start / resume ----

  // True once a param_server heartbeat was seen; `stored` = its latest version.
  bool SeenParamServer(int64_t* stored) {
    transport::Sample s;
    while (status_reader->Take(&s, 0.0)) {
      Heartbeat h;
      if (h.ParseFromString(s.payload) && h.role() == Heartbeat::PARAM_SERVER) {
        param_server_seen = true;
        param_server_version = h.version();
      }
    }
    *stored = param_server_version;
    return param_server_seen;
  }

  void ImportFrom(const Checkpoint& ckpt, const std::string& source) {
    CheckCheckpointMatches(ckpt.manifest, *robot, layouts, source, &config.train.env_config());
    learner->SetPhase(ckpt.manifest.phase());
    learner->ImportTensors(ckpt.tensors, source, /*with_optimizer_state=*/true);
  }

  // Resume from (or start the phase from) a stored checkpoint.
  void ResumeFrom(const Checkpoint& ckpt, const std::string& source, int64_t stored_version) {
    const TrainConfig::Phase phase = config.train.phase(), stored = ckpt.manifest.phase();
    if (stored == phase) {
      ImportFrom(ckpt, source);
      iteration = ckpt.manifest.iteration();
      frames = ckpt.manifest.frames();
      start_progress = ckpt.manifest.progress();
      version = stored_version;
      log->info("resuming {} from {} (version {}, iteration {}, {} frames)", PhaseName(phase),
                source, version, iteration, frames);
      if (!learner->optimizer_state_restored()) {
        log->warn("{}: no optimizer state (an older or a slimmed checkpoint): Adam's moments start from zero",
                  source);
      }
      return;
    }
    if (stored != PreviousPhase(phase) || phase == TrainConfig::TEACHER) {
      ThrowError("{}: holds a {} checkpoint; phase {} starts from {}", source, TrainConfig::Phase_Name(stored),
                 TrainConfig::Phase_Name(phase), TrainConfig::Phase_Name(PreviousPhase(phase)));
    }
    ImportFrom(ckpt, source);
    learner->SetPhase(phase);
    learner->ResetLearningRate();
    version = stored_version;
    log->info("starting {} from {} (version {})", PhaseName(phase), source, version);
  }

  bool Start(const std::atomic<bool>& stop) {
    state = "waiting for param_server";
    int64_t stored = 0;
    while (!stop.load() && !SeenParamServer(&stored)) {
      if (params.Latest(0.2)) break;  // an announcement also proves it is up
      Beat();
    }
    if (stop.load()) return false;
    // The server's latest, if it stores any (wait for its announcement).
    std::optional<ParamAnnouncement> ann;
    const auto wait_until = Clock::now() + std::chrono::duration<double>(config.cluster.learner().resume_wait_s());
    while (!stop.load()) {
      ann = params.Latest(0.2);
      SeenParamServer(&stored);
      if (ann && ann->version() >= stored) break;
      // A server whose heartbeat says it stores nothing has nothing to announce.
      if (stored == 0 && (param_server_seen || Clock::now() > wait_until)) break;
      Beat();
    }
    if (stop.load()) return false;
    if (ann && ann->version() > 0) {
      std::optional<std::string> blob;
      while (!stop.load() && !(blob = params.Fetch(ann->version(), 10.0))) {
        log->warn("version {} announced but not fetched yet; retrying", ann->version());
        Beat();
      }
      if (!blob) return false;
      const std::string source = fmt::format("param_server version {}", ann->version());
      ResumeFrom(ParseCheckpoint(*blob, source), source, ann->version());
    } else if (config.train.phase() != TrainConfig::TEACHER) {
      const TrainConfig::Phase previous = PreviousPhase(config.train.phase());
      const std::string path = config.train.start_from_best() ? BestCheckpointPath(config.run_dir, previous)
                                                              : LatestCheckpoint(ckpt_dir, previous);
      if (config.train.start_from_best() && !fs::exists(path)) {
        ThrowError("{}: field start_from_best: {} does not exist (the best {} checkpoint heft train keeps)",
                   config.path, path, TrainConfig::Phase_Name(previous));
      }
      if (path.empty()) {
        ThrowError("{}: phase {} starts from a {} checkpoint; the param_server stores none and {} has none",
                   config.path, TrainConfig::Phase_Name(config.train.phase()),
                   TrainConfig::Phase_Name(PreviousPhase(config.train.phase())), ckpt_dir);
      }
      ResumeFrom(ReadCheckpoint(path), path, 0);
    } else {
      log->info("no stored parameters: starting {} from scratch", PhaseName(config.train.phase()));
    }
    learner->SetPhase(config.train.phase());
    start_iteration = iteration;
    start_frames = frames;
    start_time = Clock::now();
    tb = std::make_unique<TensorBoardWriter>(
        (fs::path(config.run_dir) / "tensorboard" / PhaseName(config.train.phase())).string());
    progress = TrainingProgress(config.train, frames, 0, 0.0, start_progress);
    // The first version of this run: the same weights, this run's phase.
    Publish();
    first_version = version;
    state = "training";
    return true;
  }

  // ---- publishing ----

  void Publish() {
    const auto t0 = Clock::now();
    ++version;
    current_version.store(version);
    Checkpoint c = MakeTrainingCheckpoint(*robot, config.train, layouts, *learner, config.train.phase(), iteration,
                                          frames, progress);
    c.manifest.set_version(version);
    latest_blob = SerializeCheckpoint(c);
    Upload();
    log->debug("published version {} ({:.1f} MB) in {:.3f} s", version, latest_blob.size() / 1e6,
               Seconds(t0, Clock::now()));
  }

  void Upload() {
    last_upload = Clock::now();
    if (!params.Upload(version, latest_blob, config.cluster.param_server().chunk_bytes())) {
      log->warn("upload of version {} timed out (param_server busy or away); will retry", version);
    }
  }

  // Re-uploads the newest version while the param_server has not announced it.
  void CheckUploaded() {
    const auto ann = params.Latest(0.0);
    if (ann && ann->version() >= version) return;
    if (Seconds(last_upload, Clock::now()) >= config.cluster.learner().upload_retry_s()) {
      log->info("param_server has not announced version {} (it has {}); uploading again", version,
                ann ? ann->version() : 0);
      Upload();
    }
  }

  // ---- chunks ----

  void Reject(const std::string& why, const std::string& from) {
    ++counters.chunks_rejected;
    ++counters.rejected_by_reason[ReasonKey(why)];
    log->warn("rejected chunk from {}: {} ({} rejected so far)", from.empty() ? "?" : from, why,
              counters.chunks_rejected);
  }

  // ---- receiving (its own thread) ----
  //
  // Cyclone stops delivering *anything* to a process while one of its
  // keep-all readers is full (acknowledgements for its own writers
  // included), so the trajectory reader is drained by a thread that never
  // writes, into a bounded queue. When that queue is full, chunks already
  // too old to train on are retired first (counted as dropped for lag by
  // the main loop); only a queue full of fresh chunks stops the thread,
  // which is the back-pressure the workers feel.
  static constexpr size_t kMaxQueuedEntries = 256;
  struct Received {
    std::string key;
    size_t payload_bytes = 0;
    bool parsed = false;
    std::string why;  // validation failure
    bool stale = false;
    TrajectoryChunk chunk;  // arrays cleared when invalid or stale
    ChunkArrays arrays;
    RolloutSegment segment;  // points into chunk and arrays: a Received never moves
  };

  static void StripArrays(TrajectoryChunk* c) {
    TrajectoryChunk meta;
    meta.set_worker_id(c->worker_id());
    meta.set_incarnation(c->incarnation());
    meta.set_sequence(c->sequence());
    meta.set_policy_version(c->policy_version());
    meta.set_steps(c->steps());
    meta.set_envs(c->envs());
    *c = std::move(meta);
  }

  bool HoldsArrays(const Received& r) const { return r.parsed && r.why.empty() && !r.stale; }

  bool RetireStaleLocked() {
    const int64_t v = current_version.load();
    bool any = false;
    for (auto& r : queue) {
      if (HoldsArrays(*r) && v - r->chunk.policy_version() > config.cluster.learner().max_policy_lag()) {
        StripArrays(&r->chunk);
        r->arrays = ChunkArrays();
        r->stale = true;
        --held;
        any = true;
      }
    }
    return any;
  }

  void ReceiveLoop() {
    transport::Sample s;
    while (!receiver_stop.load()) {
      if (!chunk_reader->Take(&s, 0.1)) continue;
      auto r = std::make_unique<Received>();
      r->key = s.key;
      r->payload_bytes = s.payload.size();
      r->parsed = r->chunk.ParseFromString(s.payload);
      s.payload = std::string();
      if (!r->parsed) r->chunk.Clear();  // keep nothing of a partial parse
      if (r->parsed) {
        r->why = ValidateChunk(r->chunk, schema, &r->segment, &r->arrays);
        if (!r->why.empty()) StripArrays(&r->chunk);
      }
      std::unique_lock<std::mutex> lock(queue_mu);
      // Bounded in chunks holding arrays, and in entries of any kind (a flood
      // of bad messages during a long update must not grow memory).
      while (((HoldsArrays(*r) && held >= queue_capacity) || queue.size() >= kMaxQueuedEntries) &&
             !receiver_stop.load()) {
        if (!RetireStaleLocked()) queue_cv.wait_for(lock, std::chrono::milliseconds(100));
      }
      if (HoldsArrays(*r)) ++held;
      queue.push_back(std::move(r));
      queue_cv.notify_all();
    }
  }

  void StopReceiver() {
    receiver_stop = true;
    queue_cv.notify_all();
    if (receiver.joinable()) receiver.join();
  }

  // Takes the oldest received chunk, waiting up to timeout_s.
  bool NextReceived(std::unique_ptr<Received>* out, double timeout_s) {
    std::unique_lock<std::mutex> lock(queue_mu);
    if (!queue_cv.wait_for(lock, std::chrono::duration<double>(std::max(0.0, timeout_s)),
                           [&] { return !queue.empty(); })) {
      return false;
    }
    *out = std::move(queue.front());
    queue.pop_front();
    if (HoldsArrays(**out)) --held;
    queue_cv.notify_all();
    return true;
  }

  // Bounded: senders choose ids, and every restart is a new incarnation.
  LearnerCounters::PerWorker& PerWorkerEntry(const std::string& key) {
    auto& map = counters.per_worker;
    if (!map.count(key) && map.size() >= 64) {
      auto oldest = map.begin();
      for (auto it = map.begin(); it != map.end(); ++it) {
        if (it->second.last_seen < oldest->second.last_seen) oldest = it;
      }
      map.erase(oldest);
    }
    auto& e = map[key];
    e.last_seen = counters.chunks_received;
    return e;
  }

  int64_t MissingChunks() const {
    int64_t missing = 0;
    for (const auto& [key, w] : counters.per_worker) missing += std::max<int64_t>(0, w.missing());
    return missing;
  }

  bool Handle(Received& r) {
    ++counters.chunks_received;
    if (!r.parsed) {
      Reject(fmt::format("payload: {} bytes do not parse as a TrajectoryChunk (truncated?)", r.payload_bytes), r.key);
      return true;
    }
    const TrajectoryChunk& chunk = r.chunk;
    const int64_t chunk_frames = static_cast<int64_t>(chunk.steps()) * chunk.envs();
    counters.frames_received += chunk_frames;
    auto& per = PerWorkerEntry(fmt::format("{}/{}", chunk.worker_id(), chunk.incarnation()));
    // A worker incarnation numbers its chunks and DDS delivers one writer's
    // samples in order, so a sequence at or below the highest seen is the
    // same chunk again (a replay): trained on once only. Not counted as the
    // worker's.
    if (r.why.empty() && static_cast<int64_t>(chunk.sequence()) <= per.max_sequence) {
      Reject(fmt::format("field sequence: {} of {} (incarnation {:x}) came already (highest {}): a duplicate",
                         chunk.sequence(), chunk.worker_id(), chunk.incarnation(), per.max_sequence),
             chunk.worker_id());
      return true;
    }
    ++per.chunks;
    per.frames += chunk_frames;
    per.max_sequence = std::max<int64_t>(per.max_sequence, static_cast<int64_t>(chunk.sequence()));
    if (!r.why.empty()) {
      Reject(r.why, chunk.worker_id());
      return true;
    }
    const RolloutSegment& seg = r.segment;
    if (chunk.policy_version() > version || chunk.policy_version() < 1) {
      Reject(fmt::format("field policy_version: {} (this learner is at version {})", chunk.policy_version(), version),
             chunk.worker_id());
      return true;
    }
    const int64_t lag = version - chunk.policy_version();
    auto& hist = counters.lag_histogram;
    auto count_lag = [&] {
      ++hist[std::min<int64_t>(lag, static_cast<int64_t>(hist.size()) - 1)];
      lag_sum += static_cast<double>(lag);
      ++lag_count;
    };
    // A teacher-phase chunk carries only student statistics: after the phase
    // changed it is as stale as an old version (dropped, not bad input).
    const bool previous_phase = seg.student == nullptr && schema.dims.student_obs > 0 &&
                                config.train.phase() != TrainConfig::TEACHER;
    if (r.stale || previous_phase || lag > config.cluster.learner().max_policy_lag()) {
      count_lag();
      ++counters.chunks_dropped_lag;
      log->debug("dropped chunk {} of {}: lag {} > {}", chunk.sequence(), chunk.worker_id(), lag,
                 config.cluster.learner().max_policy_lag());
      return true;
    }
    if (!chunk.has_student_acted()) {
      Reject("field student_acted: missing (a worker older than this learner: a cluster upgrades together)",
             chunk.worker_id());
      return true;
    }
    if (chunk.student_acted() != learner->acting_student() && chunk.policy_version() < first_version) {
      // Acted with a version from before this run (another phase's actor): stale, not bad input.
      count_lag();
      ++counters.chunks_dropped_lag;
      log->debug("dropped chunk {} of {}: acted by the previous phase's actor (version {} < {})", chunk.sequence(),
                 chunk.worker_id(), chunk.policy_version(), first_version);
      return true;
    }
    if (chunk.student_acted() != learner->acting_student()) {
      auto actor = [](bool student) { return student ? "student" : "teacher"; };
      Reject(fmt::format("field student_acted: {}: the {} acted, but this learner's {} phase (ppo.adapter_rollout {}) "
                         "trains on the {}'s actions",
                         chunk.student_acted(), actor(chunk.student_acted()), PhaseName(config.train.phase()),
                         config::PpoConfig::AdapterRollout_Name(config.train.ppo().adapter_rollout()),
                         actor(learner->acting_student())),
             chunk.worker_id());
      return true;
    }
    try {
      learner->AddSegment(learner->segment_columns(), seg);
    } catch (const Error& e) {
      // e.g. a teacher-phase chunk (student statistics only) after the phase changed.
      Reject(e.what(), chunk.worker_id());
      return true;
    }
    count_lag();
    ++per.accepted;
    ++counters.chunks_accepted;
    batch.reward_sum += chunk.reward_sum();
    for (int k = 0; k < kNumRewardTerms && k < chunk.reward_term_sums_size(); ++k) {
      batch.term_sums[k] += chunk.reward_term_sums(k);
    }
    batch.finished += chunk.finished_episodes();
    batch.terminated += chunk.terminated_episodes();
    batch.return_sum += chunk.finished_return_sum();
    batch.length_sum += chunk.finished_length_sum();
    batch.env_seconds += chunk.env_seconds();
    batch.act_seconds += chunk.act_seconds();
    batch.samples += chunk_frames;
    if (learner->segment_columns() == columns) UpdateAndPublish();
    return true;
  }

  void UpdateAndPublish() {
    const auto t0 = Clock::now();
    last_stats = learner->UpdateFromSegments();
    const double update_s = Seconds(t0, Clock::now());
    ++iteration;
    ++counters.iterations;
    frames += batch.samples;
    last_update_time = Clock::now();
    if (counters.iterations == 1) {
      first_update_time = Clock::now();
      first_update_frames = frames;
    }
    counters.frames_trained += batch.samples;
    const double elapsed = Seconds(start_time, Clock::now());
    const double fps = (frames - start_frames) / std::max(1e-9, elapsed);
    episodes.Update(batch);
    LogIterationScalars(*tb, frames, batch, episodes, last_stats, fps, update_s, progress);
    tb->Scalar("cluster/mean_lag", lag_count > 0 ? lag_sum / lag_count : 0.0, frames);
    tb->Scalar("cluster/chunks_dropped_lag", static_cast<double>(counters.chunks_dropped_lag), frames);
    tb->Scalar("cluster/chunks_rejected", static_cast<double>(counters.chunks_rejected), frames);
    tb->Scalar("cluster/version", static_cast<double>(version + 1), frames);
    tb->Flush();
    const auto& tc = config.train;
    if (tc.log_every() > 0 && iteration % tc.log_every() == 0) {
      log->info("[{}] it {} | v{} | {:.2f}M frames | {:.0f} f/s | reward {:.3f} | ep len {:.1f} | term {:.2f} | "
                "v_loss {:.3f} | kl {:.4f} | lr {:.1e} | lag {:.2f} | dropped {} rejected {} | update {:.2f}s",
                PhaseName(tc.phase()), iteration, version + 1, frames / 1e6, fps,
                batch.reward_sum / std::max<int64_t>(1, batch.samples), episodes.mean_length,
                episodes.termination_rate, last_stats.value_loss, last_stats.kl, last_stats.learning_rate,
                lag_count > 0 ? lag_sum / lag_count : 0.0, counters.chunks_dropped_lag, counters.chunks_rejected,
                update_s);
    }
    mean_reward = batch.reward_sum / std::max<int64_t>(1, batch.samples);
    batch = RolloutStats();
    progress = TrainingProgress(tc, frames, iteration - start_iteration, elapsed, start_progress);
    Publish();
    if (config.cluster.learner().checkpoint_every() > 0 && iteration % config.cluster.learner().checkpoint_every() == 0) {
      SaveLocal();
    }
  }

  std::string SaveLocal() {
    Checkpoint c = MakeTrainingCheckpoint(*robot, config.train, layouts, *learner, config.train.phase(), iteration,
                                          frames, progress);
    c.manifest.set_version(version);
    const std::string path = CheckpointPath(ckpt_dir, config.train.phase(), iteration);
    WriteCheckpoint(path, c);
    PruneCheckpoints(ckpt_dir, config.train.phase(), config.train.keep_checkpoints());
    return path;
  }

  bool BudgetDone() const {
    const auto& tc = config.train;
    const bool frames_done = tc.max_frames() > 0 && frames >= tc.max_frames();
    const bool iterations_done = tc.max_iterations() > 0 && iteration - start_iteration >= tc.max_iterations();
    const bool time_done = tc.max_minutes() > 0 && Seconds(start_time, Clock::now()) >= 60.0 * tc.max_minutes();
    return frames_done || iterations_done || time_done;
  }

  void Beat(bool force = false) {
    const auto now = Clock::now();
    if (!force && Seconds(last_beat, now) < config.cluster.learner().heartbeat_period_s()) return;
    const double dt = Seconds(last_beat, now);
    cluster::Heartbeat h = identity.NewHeartbeat(state);
    h.set_version(version);
    h.set_frames(frames);
    h.set_frames_received(counters.frames_received);
    h.set_frames_per_second(dt > 0 ? (counters.frames_trained - beat_frames) / dt : 0.0);
    beat_frames = counters.frames_trained;
    h.set_chunks(counters.chunks_received);
    h.set_chunks_accepted(counters.chunks_accepted);
    h.set_chunks_dropped_lag(counters.chunks_dropped_lag);
    h.set_chunks_rejected(counters.chunks_rejected);
    h.set_iteration(iteration);
    for (auto v : counters.lag_histogram) h.add_lag_histogram(v);
    h.set_mean_lag(lag_count > 0 ? lag_sum / lag_count : 0.0);
    h.set_surrogate_loss(last_stats.surrogate_loss);
    h.set_value_loss(last_stats.value_loss);
    h.set_mean_reward(mean_reward);
    for (const auto& [key, count] : counters.per_worker) {
      auto* w = h.add_worker_chunks();
      const size_t slash = key.rfind('/');
      w->set_worker_id(key.substr(0, slash));
      w->set_incarnation(std::stoull(key.substr(slash + 1)));
      w->set_chunks(count.chunks);
      w->set_frames(count.frames);
      w->set_accepted(count.accepted);
      w->set_missing(count.missing());
    }
    std::string rejected;
    for (const auto& [reason, count] : counters.rejected_by_reason) rejected += fmt::format(" {}={}", reason, count);
    if (!rejected.empty()) h.set_message("rejected:" + rejected);
    h.set_chunks_missing(MissingChunks());
    last_beat = now;
    status_writer->Write(identity.id(), h.SerializeAsString());
  }

  bool Poll(double timeout_s) {
    std::unique_ptr<Received> received;
    const bool got = NextReceived(&received, timeout_s);
    if (got) Handle(*received);
    CheckUploaded();
    int64_t ignored;
    SeenParamServer(&ignored);  // keep the status queue drained
    Beat();
    return got;
  }

  transport::Bus& bus;
  transport::Bus& data_bus;
  LoadedClusterConfig config;
  ServiceIdentity identity;
  ParamClient params;
  std::shared_ptr<spdlog::logger> log;
  std::shared_ptr<const RobotModel> robot;
  EnvObsLayouts layouts;
  ChunkSchema schema;
  int columns = 0;
  std::unique_ptr<RmaLearner> learner;
  std::unique_ptr<transport::Reader> chunk_reader, status_reader;
  std::mutex queue_mu;
  std::condition_variable queue_cv;
  std::deque<std::unique_ptr<Received>> queue;
  int held = 0;  // queued chunks that still hold their arrays
  int queue_capacity = 0;
  std::atomic<int64_t> current_version{0};
  std::atomic<bool> receiver_stop{false};
  std::thread receiver;
  std::unique_ptr<transport::Writer> status_writer;
  std::unique_ptr<TensorBoardWriter> tb;
  std::string ckpt_dir;

  LearnerCounters counters;
  RolloutStats batch;
  EpisodeMeans episodes;
  UpdateStats last_stats;
  double mean_reward = 0;
  double lag_sum = 0;
  int64_t lag_count = 0;
  int64_t version = 0, iteration = 0, frames = 0, start_iteration = 0, start_frames = 0;
  int64_t first_version = 0;  // the first version this run published
  double progress = 0, start_progress = 0;
  std::string latest_blob;
  bool param_server_seen = false;
  int64_t param_server_version = 0;
  std::string state = "starting";
  Clock::time_point start_time = Clock::now(), last_upload = Clock::now(), last_beat = Clock::now();
  int64_t beat_frames = 0;
  Clock::time_point first_update_time, last_update_time;
  int64_t first_update_frames = 0;
};

LearnerService::LearnerService(transport::Bus& bus, transport::Bus& data_bus, const LoadedClusterConfig& config,
                               std::string id)
    : impl_(std::make_unique<Impl>(bus, data_bus, config, std::move(id))) {}
LearnerService::~LearnerService() = default;

bool LearnerService::Start(const std::atomic<bool>& stop) { return impl_->Start(stop); }
bool LearnerService::Poll(double timeout_s) { return impl_->Poll(timeout_s); }
bool LearnerService::BudgetDone() const { return impl_->BudgetDone(); }
int64_t LearnerService::version() const { return impl_->version; }
const LearnerCounters& LearnerService::counters() const { return impl_->counters; }
const ServiceIdentity& LearnerService::identity() const { return impl_->identity; }

LearnerResult LearnerService::Run(const std::atomic<bool>& stop) {
  auto& im = *impl_;
  im.log->info("{}: {} columns per update ({} chunks of {} envs x {} steps), max lag {}, bus {}", im.identity.id(),
               im.columns, im.config.chunks_per_update, im.config.worker_envs, im.schema.steps,
               im.config.cluster.learner().max_policy_lag(), im.data_bus.Describe());
  while (!stop.load() && !im.BudgetDone()) im.Poll(0.2);
  im.state = im.BudgetDone() ? "done" : "stopped";
  LearnerResult r;
  r.checkpoint = im.SaveLocal();
  // Make sure the final version reaches the param_server (bounded wait).
  const auto deadline = Clock::now() + std::chrono::seconds(10);
  while (Clock::now() < deadline) {
    const auto ann = im.params.Latest(0.2);
    if (ann && ann->version() >= im.version) break;
    im.CheckUploaded();
  }
  im.Beat(true);
  r.iterations = im.iteration;
  r.frames = im.frames;
  r.version = im.version;
  r.frames_per_second = (im.frames - im.start_frames) / std::max(1e-9, Seconds(im.start_time, Clock::now()));
  if (im.counters.iterations >= 2) {
    r.steady_frames_per_second =
        (im.frames - im.first_update_frames) / std::max(1e-9, Seconds(im.first_update_time, im.last_update_time));
  }
  {
    const std::string path = (fs::path(im.config.run_dir) / "learner_result.txt").string();
    const std::string text = fmt::format(
        "iterations={}\nframes={}\nversion={}\nframes_per_second={}\nsteady_frames_per_second={}\n"
        "chunks_received={}\nchunks_accepted={}\nchunks_dropped_lag={}\nchunks_rejected={}\nframes_received={}\n",
        r.iterations, r.frames, r.version, r.frames_per_second, r.steady_frames_per_second, im.counters.chunks_received,
        im.counters.chunks_accepted, im.counters.chunks_dropped_lag, im.counters.chunks_rejected,
        im.counters.frames_received);
    // Workers whose chunks were trained on, with how many.
    std::map<std::string, int64_t> accepted;
    for (const auto& [key, count] : im.counters.per_worker) accepted[key.substr(0, key.rfind('/'))] += count.accepted;
    std::string workers;
    for (const auto& [id, n] : accepted) workers += fmt::format("{}{}:{}", workers.empty() ? "" : ",", id, n);
    WriteFileAtomically(path, text + "workers_accepted=" + workers + "\nchunks_missing=" +
                                  std::to_string(im.MissingChunks()) + "\n");
  }
  im.log->info("{}: {} at version {} ({} iterations, {} frames, {:.0f} f/s)", im.identity.id(), im.state, im.version,
               r.iterations, r.frames, r.frames_per_second);
  return r;
}

}  // namespace heft::cluster
