#include "heft/rl/trainer.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <exception>
#include <filesystem>
#include <thread>

#include <fmt/ranges.h>
#include <google/protobuf/util/message_differencer.h>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/motion_library.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/rollout_buffer.h"
#include "heft/rl/tensorboard_writer.h"
#include "heft/sim/action_map.h"
#include "heft/sim/env_config.h"
#include "heft/sim/rewards.h"
#include "heft/sim/vector_env.h"

namespace heft {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using config::TrainConfig;

// The overlapped mode's acting copy draws its action noise from a stream of
// its own: a seed distinct from the learner's (the training seed mixed with
// the golden ratio's bits).
constexpr uint64_t kActingSeedSalt = 0x9e3779b97f4a7c15ull;

// overlap_rollout_with_update needs one torch thread: the BLAS pool is
// process-wide and acting sets it to one thread, so an update on more
// threads would have its pool changed under it. `source` names the config.
void CheckOverlapThreads(const TrainConfig& c, const std::string& source) {
  if (c.overlap_rollout_with_update() && c.torch_threads() != 1) {
    ThrowError("{}: field torch_threads: value {}: overlap_rollout_with_update needs torch_threads 1 (the update and "
               "the rollout thread share one BLAS pool)",
               source, c.torch_threads());
  }
}

// Joins the thread it holds when the scope ends, however it ends.
struct JoinOnExit {
  std::thread thread;
  ~JoinOnExit() {
    if (thread.joinable()) thread.join();
  }
};

}  // namespace

std::vector<std::string> TrainingEnvDifferences(const config::EnvConfig& trained, const config::EnvConfig& env) {
  std::vector<std::string> differ;
  auto check = [&](const char* name, const google::protobuf::Message& a, const google::protobuf::Message& b) {
    if (!google::protobuf::util::MessageDifferencer::Equals(a, b)) differ.push_back(name);
  };
  check("payload", trained.payload(), env.payload());
  check("randomization", trained.randomization(), env.randomization());
  check("observation_noise", trained.observation_noise(), env.observation_noise());
  check("disturbance_curriculum", trained.disturbance_curriculum(), env.disturbance_curriculum());
  check("reward", trained.reward(), env.reward());
  check("termination", trained.termination(), env.termination());
  check("pd", trained.pd(), env.pd());
  check("physics", trained.physics(), env.physics());
  return differ;
}

TrainConfig::Phase PreviousPhase(TrainConfig::Phase p) {
  return p == TrainConfig::STUDENT ? TrainConfig::ADAPTER : TrainConfig::TEACHER;
}

RolloutStats::RolloutStats() : term_sums(kNumRewardTerms, 0.0), causes(kNumTerminationCauses, 0) {}

void RolloutStats::AddStep(const VectorEnv& env) {
  causes_counted = true;
  for (int i = 0; i < env.num_envs(); ++i) {
    reward_sum += env.rewards()[i];
    for (int k = 0; k < kNumRewardTerms; ++k) term_sums[k] += env.reward_terms()[i * kNumRewardTerms + k];
    if (env.terminated()[i] || env.truncated()[i]) {
      ++finished;
      terminated += env.terminated()[i];
      if (env.terminated()[i]) ++causes[env.finished_cause()[i] % kNumTerminationCauses];
      return_sum += env.finished_return()[i];
      length_sum += env.finished_length()[i];
    }
  }
}

void EpisodeMeans::Update(const RolloutStats& r) {
  if (r.finished <= 0) return;
  mean_return = r.return_sum / r.finished;
  mean_length = r.length_sum / r.finished;
  termination_rate = static_cast<double>(r.terminated) / r.finished;
  cause_rate.clear();
  if (!r.causes_counted) return;
  cause_rate.assign(kNumTerminationCauses, 0.0);
  for (int c = 1; c < kNumTerminationCauses && c < static_cast<int>(r.causes.size()); ++c) {
    cause_rate[c] = static_cast<double>(r.causes[c]) / r.finished;
  }
}

std::string EpisodeMeans::DescribeCauses() const {
  std::string out;
  for (int c = 1; c < static_cast<int>(cause_rate.size()); ++c) {
    if (cause_rate[c] <= 0) continue;
    out += fmt::format("{}{} {:.2f}", out.empty() ? "" : " ", TerminationCauseName(static_cast<TerminationCause>(c)),
                       cause_rate[c]);
  }
  return out;
}

void LogIterationScalars(TensorBoardWriter& tb, int64_t frames, const RolloutStats& r, const EpisodeMeans& e,
                         const UpdateStats& stats, double fps, double update_s, double progress) {
  const auto& names = RewardTermNames();
  const double samples = static_cast<double>(std::max<int64_t>(1, r.samples));
  for (int k = 0; k < kNumRewardTerms; ++k) tb.Scalar("reward/" + names[k], r.term_sums[k] / samples, frames);
  tb.Scalar("reward/total", r.reward_sum / samples, frames);
  tb.Scalar("episode/return", e.mean_return, frames);
  tb.Scalar("episode/length", e.mean_length, frames);
  tb.Scalar("episode/termination_rate", e.termination_rate, frames);
  for (int c = 1; c < static_cast<int>(e.cause_rate.size()); ++c) {
    tb.Scalar(std::string("termination/") + TerminationCauseName(static_cast<TerminationCause>(c)), e.cause_rate[c],
              frames);
  }
  tb.Scalar("loss/surrogate", stats.surrogate_loss, frames);
  tb.Scalar("loss/value", stats.value_loss, frames);
  tb.Scalar("loss/entropy", stats.entropy, frames);
  tb.Scalar("loss/adapter", stats.adapter_loss, frames);
  tb.Scalar("loss/imitation", stats.imitation_loss, frames);
  tb.Scalar("policy/kl", stats.kl, frames);
  tb.Scalar("policy/learning_rate", stats.learning_rate, frames);
  tb.Scalar("policy/action_std", stats.action_std, frames);
  tb.Scalar("policy/clip_fraction", stats.clip_fraction, frames);
  tb.Scalar("perf/frames_per_second", fps, frames);
  tb.Scalar("perf/env_seconds", r.env_seconds, frames);
  tb.Scalar("perf/act_seconds", r.act_seconds, frames);
  tb.Scalar("perf/update_seconds", update_s, frames);
  tb.Scalar("perf/other_seconds", r.other_seconds, frames);
  tb.Scalar("curriculum/progress", progress, frames);
  tb.Flush();
}

Checkpoint MakeTrainingCheckpoint(const RobotModel& robot, const TrainConfig& config, const EnvObsLayouts& layouts,
                                  const RmaLearner& learner, TrainConfig::Phase phase, int64_t iteration, int64_t frames,
                                  double progress) {
  Checkpoint c;
  c.manifest.set_robot(robot.name());
  *c.manifest.mutable_config() = config;
  c.manifest.set_git_revision(GitRevision());
  c.manifest.set_phase(phase);
  c.manifest.set_iteration(iteration);
  c.manifest.set_frames(frames);
  c.manifest.set_wall_time(std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count());
  c.manifest.set_student_layout(layouts.student.Describe());
  c.manifest.set_teacher_layout(layouts.teacher.Describe());
  c.manifest.set_privileged_layout(layouts.privileged.Describe());
  c.manifest.set_critic_layout(layouts.critic.Describe());
  c.manifest.set_num_joints(robot.num_joints());
  c.manifest.set_progress(progress);
  c.tensors = learner.ExportTensors(/*with_optimizer_state=*/true);
  return c;
}

double TrainingProgress(const TrainConfig& config, int64_t frames, int64_t iterations_done, double elapsed_s,
                        double start_progress) {
  if (config.phase() != TrainConfig::TEACHER) return 1.0;
  const int64_t progress_frames = config.progress_frames() > 0 ? config.progress_frames() : config.max_frames();
  double progress;
  if (progress_frames > 0) {
    progress = static_cast<double>(frames) / static_cast<double>(progress_frames);
  } else {
    double fraction = 0.0;
    if (config.max_iterations() > 0) fraction = static_cast<double>(iterations_done) / config.max_iterations();
    if (config.max_minutes() > 0) fraction = std::max(fraction, elapsed_s / (60.0 * config.max_minutes()));
    progress = start_progress + (1.0 - start_progress) * std::min(1.0, fraction);
  }
  return std::min(1.0, progress);
}

void FinishTrainConfig(TrainConfig* c, const std::string& source) {
  if (!c->has_env_config()) ThrowError("{}: field env: must name an EnvConfig file (or give env_config inline)", source);
  ApplyEnvDefaults(c->mutable_env_config());
  ValidateEnvConfig(c->env_config(), source);
  auto fail_if = [&](bool bad, const char* field, double value, const char* expected) {
    if (bad) ThrowError("{}: field {}: value {}: expected {}", source, field, value, expected);
  };
  const auto& p = c->ppo();
  fail_if(p.rollout_length() < 1, "ppo.rollout_length", p.rollout_length(), ">= 1");
  fail_if(p.epochs() < 1, "ppo.epochs", p.epochs(), ">= 1");
  fail_if(p.minibatches() < 1, "ppo.minibatches", p.minibatches(), ">= 1");
  fail_if(!(p.gamma() > 0 && p.gamma() <= 1), "ppo.gamma", p.gamma(), "in (0, 1]");
  fail_if(!(p.lambda() >= 0 && p.lambda() <= 1), "ppo.lambda", p.lambda(), "in [0, 1]");
  fail_if(!(p.clip() > 0), "ppo.clip", p.clip(), "> 0");
  fail_if(!(p.learning_rate() > 0), "ppo.learning_rate", p.learning_rate(), "> 0");
  fail_if(!(p.max_off_policy_weight() >= 1), "ppo.max_off_policy_weight", p.max_off_policy_weight(), ">= 1");
  fail_if(c->network().latent_dim() < 1, "network.latent_dim", c->network().latent_dim(), ">= 1");
  fail_if(c->torch_threads() < 1, "torch_threads", c->torch_threads(), ">= 1");
  fail_if(c->max_frames() < 0, "max_frames", static_cast<double>(c->max_frames()), ">= 0");
  fail_if(c->max_minutes() < 0, "max_minutes", c->max_minutes(), ">= 0");
  CheckOverlapThreads(*c, source);
  if (c->max_frames() == 0 && c->max_iterations() == 0 && c->max_minutes() == 0) {
    ThrowError("{}: no budget: set max_frames, max_iterations or max_minutes", source);
  }
  if (!c->has_run_dir() || c->run_dir().empty()) ThrowError("{}: field run_dir: must name an output directory", source);
  if (c->start_from_best() && c->phase() == TrainConfig::TEACHER) {
    ThrowError("{}: field start_from_best: a TEACHER phase has no previous phase to start from", source);
  }
  if (c->has_validation()) {
    if (c->validation().motions().empty()) {
      ThrowError("{}: field validation.motions: must name a motion library of held-out clips", source);
    }
    const double kg = c->validation().payload_kg();
    fail_if(!(kg >= 0 && kg <= 200), "validation.payload_kg", kg, "in [0, 200] kg");
  }
}

namespace {

// env_config from `env` and `env_overrides` (paths relative to `path`).
void BuildEnvConfig(const std::string& path, TrainConfig* c) {
  if (!c->has_env() || c->env().empty()) ThrowError("{}: field env: must name an EnvConfig file", path);
  *c->mutable_env_config() = LoadEnvConfig(ResolveRelativeTo(path, c->env()));
  for (const auto& o : c->env_overrides()) {
    ApplyTextProtoOverride(o, c->mutable_env_config());
    // A caps file named by an override is relative to this file, as the
    // env config's own is relative to the env config.
    auto* p = c->mutable_env_config()->mutable_payload();
    if (o.rfind("payload.caps_file=", 0) == 0 && !p->caps_file().empty()) {
      p->set_caps_file(ResolveRelativeTo(path, p->caps_file()));
    }
  }
}

}  // namespace

void ApplyTrainOverrides(const std::vector<std::string>& overrides, const std::string& path, TrainConfig* c) {
  bool env_changed = false;
  for (const auto& o : overrides) {
    ApplyTextProtoOverride(o, c);
    env_changed = env_changed || o.rfind("env=", 0) == 0 || o.rfind("env_overrides=", 0) == 0;
  }
  if (!env_changed) return;
  BuildEnvConfig(path, c);
  // An env_config.* override of the same call applies to the rebuilt one.
  for (const auto& o : overrides) {
    if (o.rfind("env_config.", 0) == 0) ApplyTextProtoOverride(o, c);
  }
}

TrainConfig LoadTrainConfig(const std::string& path) {
  auto c = LoadTextProto<TrainConfig>(path);
  if (!c.has_env_config()) {
    BuildEnvConfig(path, &c);
  } else if (c.env_config().has_robot()) {
    c.mutable_env_config()->set_robot(ResolveRelativeTo(path, c.env_config().robot()));
  }
  if (c.has_motions() && !c.motions().empty()) c.set_motions(ResolveRelativeTo(path, c.motions()));
  if (c.has_run_dir() && !c.run_dir().empty()) c.set_run_dir(ResolveRelativeTo(path, c.run_dir()));
  if (c.has_validation() && !c.validation().motions().empty()) {
    c.mutable_validation()->set_motions(ResolveRelativeTo(path, c.validation().motions()));
  }
  FinishTrainConfig(&c, path);
  return c;
}

std::string PhaseStartCheckpoint(const TrainConfig& config, bool* same_phase) {
  const std::string ckpt_dir = (fs::path(config.run_dir()) / "checkpoints").string();
  const TrainConfig::Phase phase = config.phase();
  std::string from = config.resume() ? LatestCheckpoint(ckpt_dir, phase) : "";
  *same_phase = !from.empty();
  if (!from.empty() || phase == TrainConfig::TEACHER) return from;
  const TrainConfig::Phase previous = PreviousPhase(phase);
  if (config.start_from_best()) {
    from = BestCheckpointPath(config.run_dir(), previous);
    if (!fs::exists(from)) {
      ThrowError("{}: phase {} starts from the best {} checkpoint (start_from_best), and there is none: train {} "
                 "with a validation set first, or set start_from_best: false",
                 from, TrainConfig::Phase_Name(phase), TrainConfig::Phase_Name(previous),
                 TrainConfig::Phase_Name(previous));
    }
    return from;
  }
  from = LatestCheckpoint(ckpt_dir, previous);
  if (from.empty()) {
    ThrowError("{}: phase {} starts from a {} checkpoint, and there is none", ckpt_dir, TrainConfig::Phase_Name(phase),
               TrainConfig::Phase_Name(previous));
  }
  return from;
}

LearnerDims LearnerDimsFor(const EnvObsLayouts& layouts, int num_joints) {
  LearnerDims dims;
  dims.teacher_obs = layouts.teacher.dim();
  dims.student_obs = layouts.student.dim();
  dims.privileged_obs = layouts.privileged.dim();
  dims.critic_obs = layouts.critic.dim();
  dims.actions = num_joints;
  dims.encoder_hidden_inputs = EncoderHiddenColumns(layouts);
  return dims;
}

std::shared_ptr<const MotionSet> LoadTrainingMotions(const TrainConfig& c, const RobotModel& robot) {
  if (c.has_motions() && !c.motions().empty()) {
    auto lib = MotionLibrary::Open(c.motions());
    if (lib->robot() != robot.name()) {
      ThrowError("{}: library is for robot '{}', the config trains '{}'", c.motions(), lib->robot(), robot.name());
    }
    std::vector<int> train;
    for (size_t i = 0; i < lib->size(); ++i) {
      if (lib->entry(i).split.empty() || lib->entry(i).split == "train") train.push_back(static_cast<int>(i));
    }
    if (train.empty()) ThrowError("{}: no clips in the train split", c.motions());
    return lib->LoadSet(train);
  }
  auto set = std::make_shared<MotionSet>();
  set->Add(std::make_shared<Clip>(MakeStandingClip(robot, 10.0)));
  set->Add(std::make_shared<Clip>(MakeSquatSwayClip(robot, 10.0)));
  return set;
}

TrainResult Train(const TrainConfig& config, std::shared_ptr<const MotionSet> motions,
                  const std::function<void(const IterationReport&)>& observer) {
  auto log = GetLogger("train");
  const auto& ec = config.env_config();
  auto robot = RobotModel::Load(ec.robot());
  if (!motions) motions = LoadTrainingMotions(config, *robot);
  VectorEnv env(ec, robot, motions);
  const auto& layouts = env.layouts();
  const int n = env.num_envs();
  const TrainConfig::Phase phase = config.phase();

  const LearnerDims dims = LearnerDimsFor(layouts, robot->num_joints());
  RmaLearner learner(config.network(), config.ppo(), dims, n, config.seed(), config.torch_threads());

  // Resume this phase, or start from the previous phase's weights.
  const std::string ckpt_dir = (fs::path(config.run_dir()) / "checkpoints").string();
  int64_t iteration = 0, frames = 0;
  double start_progress = 0.0;
  bool same_phase = false;
  const std::string resume_from = PhaseStartCheckpoint(config, &same_phase);
  if (!resume_from.empty()) {
    const Checkpoint ckpt = ReadCheckpoint(resume_from);
    CheckCheckpointMatches(ckpt.manifest, *robot, layouts, resume_from, &ec);
    learner.SetPhase(ckpt.manifest.phase());
    learner.ImportTensors(ckpt.tensors, resume_from, /*with_optimizer_state=*/true);
    if (same_phase) {
      iteration = ckpt.manifest.iteration();
      frames = ckpt.manifest.frames();
      start_progress = ckpt.manifest.progress();
      if (!learner.optimizer_state_restored()) {
        log->warn("{}: no optimizer state (an older or a slimmed checkpoint): Adam's moments start from zero",
                  resume_from);
      }
    }
    log->info("{} from {} (iteration {}, {} frames)", same_phase ? "resuming" : "starting", resume_from,
              ckpt.manifest.iteration(), ckpt.manifest.frames());
    if (ckpt.manifest.config().has_env_config()) {
      const auto differ = TrainingEnvDifferences(ckpt.manifest.config().env_config(), ec);
      if (!differ.empty()) {
        const auto& was = ckpt.manifest.config().env_config().payload();
        const std::string caps =
            was.global_cap_kg() != ec.payload().global_cap_kg()
                ? fmt::format(" (payload cap: {} kg there, {} kg here)", was.global_cap_kg(), ec.payload().global_cap_kg())
                : "";
        log->warn("{}: this phase's env differs from the one the checkpoint was trained in: {}{}; env_overrides "
                  "can set them to the checkpoint's",
                  resume_from, fmt::join(differ, ", "), caps);
      }
    }
  }
  learner.SetPhase(phase);
  if (!same_phase) learner.ResetLearningRate();

  TensorBoardWriter tb((fs::path(config.run_dir()) / "tensorboard" / PhaseName(phase)).string());
  const int64_t start_frames = frames, start_iteration = iteration;
  const auto start = Clock::now();
  // Training time, without the time the observer takes (evaluations).
  double observer_s = 0;
  auto elapsed_s = [&] { return std::chrono::duration<double>(Clock::now() - start).count() - observer_s; };
  double progress = start_progress;

  auto save = [&](TrainResult* result) {
    const std::string path = CheckpointPath(ckpt_dir, phase, iteration);
    WriteCheckpoint(path, MakeTrainingCheckpoint(*robot, config, layouts, learner, phase, iteration, frames, progress));
    PruneCheckpoints(ckpt_dir, phase, config.keep_checkpoints());
    result->checkpoint = path;
  };

  env.Reset();
  std::vector<float> actions(static_cast<size_t>(n) * dims.actions);
  TrainResult result;
  EpisodeMeans episodes;
  double next_timed_checkpoint_s = 60.0 * config.checkpoint_every_minutes();
  double previous_bookkeeping_s = 0;
  const int64_t steps_per_iteration = static_cast<int64_t>(config.ppo().rollout_length()) * n;

  // Overlapped mode: an acting copy of the learner (its own random stream,
  // no rollout storage of its own) collects the next rollout into a buffer
  // on a second thread while the learner updates on the last one.
  const bool overlap = config.overlap_rollout_with_update();
  // Again here: a caller may change threads after FinishTrainConfig.
  CheckOverlapThreads(config, fmt::format("train config (run_dir {})", config.run_dir()));
  std::unique_ptr<RmaLearner> actor;
  std::unique_ptr<RolloutBuffer> buffer;
  RolloutStats buffered_stats;  // the buffered rollout's
  bool have_buffered = false;
  if (overlap) {
    config::PpoConfig acting_ppo = config.ppo();
    acting_ppo.set_rollout_length(1);
    actor = std::make_unique<RmaLearner>(config.network(), acting_ppo, dims, n, config.seed() ^ kActingSeedSalt,
                                         config.torch_threads());
    actor->SetPhase(phase);
    buffer = std::make_unique<RolloutBuffer>(dims, config.ppo().rollout_length(), n);
  }
  // One rollout with `policy`'s frozen parameters into `buffer`.
  auto collect = [&](RmaLearner& policy, RolloutStats& stats) {
    buffer->Begin(phase == TrainConfig::TEACHER);
    for (int t = 0; t < buffer->steps(); ++t) {
      const ObsBatch obs{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()};
      const auto t0 = Clock::now();
      buffer->RecordInputs(t, obs);
      policy.Sample(obs, n, buffer->actions(t), buffer->log_prob(t), nullptr);
      const auto t1 = Clock::now();
      env.Step(buffer->actions(t));
      stats.env_seconds += std::chrono::duration<double>(Clock::now() - t1).count();
      stats.act_seconds += std::chrono::duration<double>(t1 - t0).count();
      buffer->RecordResults(t, env.rewards(), env.terminated(), env.truncated(), env.final_critic_obs());
      stats.AddStep(env);
    }
    buffer->RecordLast(env.critic_obs());
  };
  // Whether a budget is spent at these frames, iterations and seconds.
  auto budget_spent = [&](int64_t at_frames, int64_t iterations_done, double seconds) {
    return (config.max_frames() > 0 && at_frames >= config.max_frames()) ||
           (config.max_iterations() > 0 && iterations_done >= config.max_iterations()) ||
           (config.max_minutes() > 0 && seconds >= 60.0 * config.max_minutes());
  };
  // Whether the budget ends with the next update, so that no rollout is
  // collected for an iteration that will not run (a time budget: when the
  // last iteration's time would cross it).
  double last_iteration_s = 0;
  auto ends_after_next_update = [&] {
    return budget_spent(frames + steps_per_iteration, iteration + 1 - start_iteration, elapsed_s() + last_iteration_s);
  };

  while (true) {
    if (budget_spent(frames, iteration - start_iteration, elapsed_s())) break;

    const auto iteration_start = Clock::now();
    // WPC progress p (a resumed run continues from where it stopped).
    progress = TrainingProgress(config, frames, iteration - start_iteration, elapsed_s(), start_progress);

    RolloutStats rollout;
    UpdateStats stats;
    double update_s = 0;
    if (!overlap) {
      env.SetProgress(progress);
      while (!learner.RolloutFull()) {
        const ObsBatch obs{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()};
        const auto t0 = Clock::now();
        learner.Act(obs, actions.data());
        const auto t1 = Clock::now();
        env.Step(actions.data());
        rollout.env_seconds += std::chrono::duration<double>(Clock::now() - t1).count();
        rollout.act_seconds += std::chrono::duration<double>(t1 - t0).count();
        learner.Record(env.rewards(), env.terminated(), env.truncated(), env.final_critic_obs());
        rollout.AddStep(env);
      }
      const ObsBatch last{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()};
      const auto update_start = Clock::now();
      stats = learner.Update(last);
      update_s = std::chrono::duration<double>(Clock::now() - update_start).count();
      // Other: the iteration so far less env, act and update, plus the
      // previous iteration's logging and checkpointing.
      rollout.other_seconds = std::chrono::duration<double>(Clock::now() - iteration_start).count() - update_s -
                              rollout.env_seconds - rollout.act_seconds + previous_bookkeeping_s;
    } else {
      // The rollout trained on now: collected during the previous update,
      // or (the first of a sitting) now, with the current parameters.
      double serial_s = 0;
      if (!have_buffered) {
        actor->ImportTensors(learner.ExportTensors(), "learner");
        env.SetProgress(progress);
        buffered_stats = RolloutStats();
        collect(*actor, buffered_stats);
        serial_s = buffered_stats.env_seconds + buffered_stats.act_seconds;
      }
      learner.AddSegment(0, buffer->segment());  // copies what it keeps
      rollout = buffered_stats;
      // The next rollout acts with these parameters (from before this
      // update) while the update runs.
      const bool collect_next = !ends_after_next_update();
      RolloutStats next_stats;
      std::exception_ptr collect_error, update_error;
      {
        JoinOnExit collector;
        if (collect_next) {
          actor->ImportTensors(learner.ExportTensors(), "learner");
          env.SetProgress(TrainingProgress(config, frames + steps_per_iteration, iteration + 1 - start_iteration,
                                           elapsed_s(), start_progress));
          collector.thread = std::thread([&] {
            try {
              collect(*actor, next_stats);
            } catch (...) {
              collect_error = std::current_exception();
            }
          });
        }
        const auto update_start = Clock::now();
        try {
          stats = learner.UpdateFromSegments();
        } catch (...) {
          update_error = std::current_exception();
        }
        update_s = std::chrono::duration<double>(Clock::now() - update_start).count();
      }
      if (update_error) std::rethrow_exception(update_error);
      if (collect_error) std::rethrow_exception(collect_error);
      buffered_stats = next_stats;
      have_buffered = collect_next;
      // The profile: env and act of the rollouts collected during this
      // iteration (the first one's, if it was, and the one collected during
      // the update); other = the iteration less those serial seconds and
      // the longer of the update and the rollout it overlapped, plus the
      // previous iteration's logging and checkpointing.
      const double overlapped_s = std::max(update_s, next_stats.env_seconds + next_stats.act_seconds);
      const double first_env_s = serial_s > 0 ? rollout.env_seconds : 0.0;
      const double first_act_s = serial_s > 0 ? rollout.act_seconds : 0.0;
      rollout.env_seconds = first_env_s + next_stats.env_seconds;
      rollout.act_seconds = first_act_s + next_stats.act_seconds;
      rollout.other_seconds = std::chrono::duration<double>(Clock::now() - iteration_start).count() - serial_s -
                              overlapped_s + previous_bookkeeping_s;
    }
    const auto update_end = Clock::now();
    last_iteration_s = std::chrono::duration<double>(update_end - iteration_start).count() + previous_bookkeeping_s;
    ++iteration;
    const int64_t steps = steps_per_iteration;
    frames += steps;
    rollout.samples = steps;

    // Logs.
    const double fps = (frames - start_frames) / std::max(1e-9, elapsed_s());
    episodes.Update(rollout);
    result.mean_episode_return = episodes.mean_return;
    result.mean_episode_length = episodes.mean_length;
    result.termination_rate = episodes.termination_rate;
    LogIterationScalars(tb, frames, rollout, episodes, stats, fps, update_s, progress);

    if (config.log_every() > 0 && iteration % config.log_every() == 0) {
      // ETA from whichever budget ends first.
      double eta = 1e30;
      if (config.max_frames() > 0) eta = std::min(eta, (config.max_frames() - frames) / std::max(fps, 1e-9));
      if (config.max_iterations() > 0) {
        const double per_it = elapsed_s() / std::max<int64_t>(1, iteration - start_iteration);
        eta = std::min(eta, (config.max_iterations() - (iteration - start_iteration)) * per_it);
      }
      if (config.max_minutes() > 0) eta = std::min(eta, 60.0 * config.max_minutes() - elapsed_s());
      const std::string causes = episodes.DescribeCauses();
      const std::string adapter =
          phase == TrainConfig::TEACHER ? "" : fmt::format(" | adapt {:.4f}", stats.adapter_loss);
      log->info("[{}] it {} | {:.2f}M frames | {:.0f} f/s | ETA {:.0f}s | reward {:.3f} | ep len {:.1f} | "
                "term {:.2f}{} | v_loss {:.3f} | kl {:.4f} | lr {:.1e} | std {:.3f} | "
                "env {:.2f}s act {:.2f}s update {:.2f}s{} other {:.2f}s{}",
                PhaseName(phase), iteration, frames / 1e6, fps, std::max(0.0, eta),
                rollout.reward_sum / steps, result.mean_episode_length, result.termination_rate,
                causes.empty() ? "" : " (" + causes + ")", stats.value_loss,
                stats.kl, stats.learning_rate, stats.action_std, rollout.env_seconds, rollout.act_seconds, update_s,
                overlap ? " (overlapped)" : "", rollout.other_seconds, adapter);
    }
    bool saved = false;
    if (config.checkpoint_every() > 0 && iteration % config.checkpoint_every() == 0) {
      save(&result);
      saved = true;
    }
    if (config.checkpoint_every_minutes() > 0 && elapsed_s() >= next_timed_checkpoint_s) {
      if (!saved) save(&result);
      saved = true;
      next_timed_checkpoint_s += 60.0 * config.checkpoint_every_minutes();
    }
    previous_bookkeeping_s = std::chrono::duration<double>(Clock::now() - update_end).count();
    if (observer) {
      const auto observer_start = Clock::now();
      IterationReport r;
      if (saved) r.checkpoint = result.checkpoint;
      r.iteration = iteration;
      r.frames = frames;
      r.seconds = elapsed_s();
      r.mean_reward = rollout.reward_sum / steps;
      r.mean_episode_length = result.mean_episode_length;
      r.termination_rate = result.termination_rate;
      observer(r);
      observer_s += std::chrono::duration<double>(Clock::now() - observer_start).count();
    }
  }
  save(&result);
  result.iterations = iteration;
  result.frames = frames;
  result.frames_per_second = (frames - start_frames) / std::max(1e-9, elapsed_s());
  return result;
}

}  // namespace heft
