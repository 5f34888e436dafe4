// `heft train`, `heft export`, and `heft demo`: the embedded training job.
#include "apps/heft/train_commands.h"

#include <cstdio>
#include <filesystem>

#include <fmt/ranges.h>

#include "apps/heft/commands.h"
#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/eval/metrics.h"
#include "heft/eval/recording.h"
#include "heft/eval/rollout.h"
#include "heft/eval/validation.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/procedural.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/deployable_policy.h"
#include "heft/rl/onnx_policy.h"
#include "heft/robot/robot_model.h"
#include "heft/rl/rma_learner.h"
#include "heft/rl/shipped_manifest.h"
#include "heft/rl/trainer.h"

namespace heft::cli {
namespace {

namespace fs = std::filesystem;
using config::TrainConfig;

TrainConfig::Phase ParsePhase(const std::string& name) {
  std::string upper = name;
  for (auto& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  TrainConfig::Phase phase;
  if (!TrainConfig::Phase_Parse(upper, &phase)) {
    ThrowError("--phase '{}': expected teacher, adapter or student", name);
  }
  return phase;
}

// The deployable subset of a checkpoint.
Checkpoint DeployableSubset(const Checkpoint& c, const std::string& source) {
  if (c.manifest.phase() == TrainConfig::TEACHER) {
    ThrowError("{}: a TEACHER checkpoint's student is untrained; export an ADAPTER or STUDENT checkpoint", source);
  }
  Checkpoint out;
  out.manifest = c.manifest;
  for (const auto& [name, t] : c.tensors) {
    if (name.rfind("student_actor.", 0) == 0 || name.rfind("adapter.", 0) == 0 || name.rfind("student_norm.", 0) == 0) {
      out.tensors[name] = t;
    }
  }
  return out;
}

// A learner holding a checkpoint's weights, sized for `num_envs`.
std::unique_ptr<RmaLearner> LearnerFor(const Checkpoint& c, const EnvObsLayouts& layouts, int num_joints, int num_envs,
                                       const std::string& source) {
  const LearnerDims dims = LearnerDimsFor(layouts, num_joints);
  const auto& tc = c.manifest.config();
  auto learner = std::make_unique<RmaLearner>(tc.network(), tc.ppo(), dims, num_envs, 1, tc.torch_threads());
  learner->ImportTensors(c.tensors, source);
  return learner;
}

// The checkpoint's deterministic rollouts of every clip (no payload,
// randomization or noise), with the playback arrays `heft view` reads.
std::vector<RolloutTrace> RolloutCheckpoint(const std::string& path, const TrainConfig& tc,
                                            std::shared_ptr<const RobotModel> robot,
                                            std::shared_ptr<const MotionSet> motions, bool student) {
  const Checkpoint c = ReadCheckpoint(path);
  const int batch = std::min<int>(static_cast<int>(motions->size()), 32);
  auto layouts = BuildObsLayouts(tc.env_config(), robot->num_joints(), robot->num_keypoints());
  auto learner = LearnerFor(c, layouts, robot->num_joints(), batch, path);
  return RunRollouts(tc.env_config(), robot, motions, [&](const VectorEnv& env, float* actions) {
    learner->ActDeterministic(ObsBatch{env.teacher_obs(), env.student_obs(), env.privileged_obs(), env.critic_obs()},
                              student, actions);
  });
}

}  // namespace

int TrainCommand(const TrainOptions& o) {
  TrainConfig c = LoadTrainConfig(o.config);
  ApplyTrainOverrides(o.overrides, o.config, &c);
  if (!o.phase.empty()) c.set_phase(ParsePhase(o.phase));
  if (o.minutes > 0) c.set_max_minutes(o.minutes);
  FinishTrainConfig(&c, o.config);
  // With a validation set, checkpoint selection (heft/eval/validation.h).
  ValidatedTraining v;
  if (c.has_validation()) {
    v = TrainWithValidation(c);
  } else {
    v.train = Train(c);
  }
  const TrainResult& r = v.train;
  std::printf("trained %s: %lld iterations, %.2fM frames at %.0f frames/s; last checkpoint %s\n",
              TrainConfig::Phase_Name(c.phase()).c_str(), static_cast<long long>(r.iterations), r.frames / 1e6,
              r.frames_per_second, r.checkpoint.c_str());
  if (v.best) {
    std::printf("best on the validation clips (%s): %s iteration %lld, %s, kept as %s; its rows: %s\n",
                c.validation().motions().c_str(), v.best->phase.c_str(), static_cast<long long>(v.best->iteration),
                CheckpointSelector::Describe(*v.best).c_str(), v.best_path.c_str(), v.csv_path.c_str());
  }
  return 0;
}

namespace {

// What a deployment needs to know besides the graph, as BeyondMimic's
// exports name it (comma-separated lists in the robot's joint order),
// from the policy's robot and env config.
std::map<std::string, std::string> OnnxDeployMetadata(const Checkpoint& d, const std::string& source) {
  const config::CheckpointManifest& m = d.manifest;
  if (m.robot() != "g1" && m.robot() != "l7") {
    ThrowError("{}: field robot: '{}': heft exports ONNX for g1 and l7", source, m.robot());
  }
  if (!m.config().has_env_config()) ThrowError("{}: field config.env_config: missing", source);
  const config::EnvConfig& env = m.config().env_config();
  auto robot = RobotModel::Load(RobotSpecPath(m.robot()));
  std::vector<double> scale = robot->action_scale();
  for (double& x : scale) x *= env.action().scale_multiplier();
  const bool raw_reference = env.action().offset() == config::ActionConfig::RAW_REFERENCE;
  return {
      {"robot", m.robot()},
      {"joint_names", fmt::format("{}", fmt::join(robot->joint_names(), ","))},
      {"default_joint_pos", fmt::format("{}", fmt::join(robot->default_pos(), ","))},
      {"joint_stiffness", fmt::format("{}", fmt::join(robot->kp(), ","))},
      {"joint_damping", fmt::format("{}", fmt::join(robot->kd(), ","))},
      {"action_scale", fmt::format("{}", fmt::join(scale, ","))},
      // q* = offset + action_scale * clip(a, -action_clip, action_clip)
      {"action_offset", raw_reference ? "reference_joint_pos" : "default_joint_pos"},
      {"action_clip", fmt::format("{}", robot->spec().action_clip())},
      {"observation_layout", m.student_layout()},
      {"observation_clip", fmt::format("{}", m.config().network().observation_clip())},
      {"control_rate_hz", fmt::format("{}", 1.0 / env.control_dt())},
      {"latent_dim", fmt::format("{}", d.tensors.count("adapter.0.weight") ? m.config().network().latent_dim() : 0)},
      {"heft_git_revision", m.git_revision()},
  };
}

int ExportOnnx(const ExportOptions& o, const Checkpoint& d, config::TensorEncoding precision) {
  if (precision != config::FLOAT32) {
    ThrowError("--precision {}: --format onnx writes float32 weights (reduced precision is heft's own .policy "
               "format's)", o.precision);
  }
  OnnxMlpPolicy onnx = OnnxPolicyFromCheckpoint(d, o.checkpoint);
  onnx.metadata = OnnxDeployMetadata(d, o.checkpoint);
  WriteOnnxPolicy(o.out, onnx);
  // Read back as every consumer will (the graph matched, its shapes checked).
  const DeployablePolicy back = DeployablePolicy::Load(o.out);
  std::printf("exported %s (ONNX opset 17, weights in %s.data): student %d inputs -> %d actions, adapter latent %d\n",
              o.out.c_str(), fs::path(o.out).filename().c_str(), back.observation_dim(), back.action_dim(),
              back.latent_dim());
  return 0;
}

}  // namespace

int ExportCommand(const ExportOptions& o) {
  const config::TensorEncoding precision = ParsePrecision(o.precision, "--precision");
  std::string format = o.format;
  if (format.empty()) format = IsOnnxPath(o.out) ? "onnx" : "policy";
  if (format != "onnx" && format != "policy") ThrowError("--format '{}': expected policy or onnx", o.format);
  if (format == "onnx" && !IsOnnxPath(o.out)) ThrowError("--out {}: an ONNX export's name ends in .onnx", o.out);
  if (format == "policy" && IsOnnxPath(o.out)) {
    ThrowError("--out {}: a .onnx name with --format policy (heft's format); use --format onnx", o.out);
  }
  if (IsOnnxPath(o.checkpoint)) {
    ThrowError("--checkpoint {}: heft export reads training checkpoints and .policy exports, not ONNX", o.checkpoint);
  }
  const Checkpoint c = ReadCheckpoint(o.checkpoint);
  Checkpoint d = DeployableSubset(c, o.checkpoint);
  if (format == "onnx") return ExportOnnx(o, d, precision);
  const config::TensorEncoding source = c.manifest.deploy_weights();
  if (source != config::FLOAT32 && source != precision) {
    std::fprintf(stderr,
                 "heft export: %s's weights were already rounded to %s at its export; this %s export starts from "
                 "those values, not from the training checkpoint's float32 weights\n",
                 o.checkpoint.c_str(), PrecisionName(source), PrecisionName(precision));
  }
  if (precision == config::INT8_ROW_SCALED) {
    std::fprintf(stderr,
                 "heft export: int8 weights (per-row scales) moved the shipped G1 student's actions by up to 5.7e-2 "
                 "against float32, over the 1e-3 budget (docs/teleop.md); measure this policy with heft bench teleop "
                 "--error-policy on its float32 export before deploying it\n");
  }
  QuantizeDeployable(precision, &d.manifest, &d.tensors);
  ExportDeployablePolicy(o.out, d.manifest, d.tensors);
  const DeployablePolicy p = DeployablePolicy::Load(o.out);
  std::printf("exported %s: student %d inputs -> %d actions, adapter latent %d, %s weights (%.2f MB as read per tick "
              "by the %s kernel)\n",
              o.out.c_str(), p.observation_dim(), p.action_dim(), p.latent_dim(), PrecisionName(p.precision()),
              p.weight_bytes() / 1e6, GemvKernelName(p.kernel()));
  return 0;
}

int CheckpointSlimCommand(const std::string& in, const std::string& out) {
  try {
    if (fs::exists(out) && fs::equivalent(in, out)) ThrowError("--out {}: is the input checkpoint", out);
    Checkpoint c = ReadCheckpoint(in);
    size_t dropped = 0;
    for (auto it = c.tensors.begin(); it != c.tensors.end();) {
      if (it->first.rfind("optimizer.", 0) == 0) {
        dropped += it->second.data.size();
        it = c.tensors.erase(it);
      } else {
        ++it;
      }
    }
    WriteCheckpoint(out, c);
    std::printf("%s: %s without its optimizer state (%zu values dropped), %ju bytes\n", out.c_str(), in.c_str(),
                dropped, static_cast<uintmax_t>(fs::file_size(out)));
    return 0;
  } catch (const Error& e) {
    std::fprintf(stderr, "heft checkpoint slim: %s\n", e.what());
    return 2;
  }
}

int ChecksumCommand(const std::vector<std::string>& files, const std::string& manifest) {
  if (manifest.empty() && files.empty()) ThrowError("heft checksum: give files, or --manifest");
  if (!manifest.empty()) {
    const config::ShippedManifest m = LoadShippedManifest(manifest);
    const fs::path dir = fs::path(manifest).parent_path();
    for (const auto& f : m.files()) {
      const std::string path = (dir / f.path()).string();
      CheckShippedEntry(f, path, ReadFileBytes(path), manifest);
      std::printf("ok %s (%lld bytes, CRC-64 %ju)\n", path.c_str(), static_cast<long long>(f.size()),
                  static_cast<uintmax_t>(f.crc64()));
    }
    return 0;
  }
  for (const auto& f : files) {
    const std::string bytes = ReadFileBytes(f);
    std::printf("%ju %zu %s\n", static_cast<uintmax_t>(Crc64(bytes)), bytes.size(), f.c_str());
  }
  return 0;
}

int TrainDemo(const DemoOptions& o) {
  auto log = GetLogger("demo");
  auto robot = RobotModel::Load(RobotSpecPath(o.robot));
  const std::string run = o.run_dir.empty() ? SourcePath("runs/demo_" + robot->name()) : o.run_dir;
  fs::create_directories(run);

  // 1. A small motion library: standing, slow walks and the procedural mix.
  const std::string lib_dir = run + "/motions";
  {
    MotionLibraryWriter writer(lib_dir, robot->name(), robot->joint_names(), robot->keypoint_names(), 50.0, true);
    writer.Add(MakeStandingClip(*robot, 8.0), nullptr, "builtin:standing");
    writer.Add(MakeSquatSwayClip(*robot, 8.0), nullptr, "builtin:squat_sway");
    auto specs = SlowWalkSpecs(o.clips / 2, 1);
    const auto mix = ProceduralSpecs(o.clips - o.clips / 2, 2);
    specs.insert(specs.end(), mix.begin(), mix.end());
    for (const auto& s : specs) writer.Add(GenerateMotion(*robot, s), nullptr, "procedural:" + s.name);
    writer.Finish();
  }
  log->info("step 1/4: wrote {} clips to {}", o.clips + 2, lib_dir);

  // 2-3. Teacher, then adapter and student.
  auto phase_config = [&](const std::string& name, double minutes) {
    TrainConfig c = LoadTrainConfig(SourcePath("configs/train/" + robot->name() + "_" + name + ".textproto"));
    c.set_run_dir(run);
    c.set_motions(lib_dir);
    c.set_max_minutes(minutes);
    c.set_resume(true);
    c.mutable_env_config()->mutable_payload()->set_global_cap_kg(o.payload_cap_kg);
    FinishTrainConfig(&c, "demo");
    return c;
  };
  const TrainConfig teacher = phase_config("teacher", o.teacher_minutes);
  log->info("step 2/4: training the teacher for {} min (TensorBoard: {}/tensorboard)", o.teacher_minutes, run);
  const TrainResult tr = Train(teacher);
  log->info("step 3/4: distilling the adapter ({} min) and fine-tuning the student ({} min)", o.adapter_minutes,
            o.student_minutes);
  Train(phase_config("adapter", o.adapter_minutes));
  const TrainConfig student = phase_config("student", o.student_minutes);
  const TrainResult sr = Train(student);

  // 4. Evaluate both, export the deployable student.
  auto motions = LoadTrainingMotions(teacher, *robot);
  const EvalMetrics te = ComputeMetrics(RolloutCheckpoint(tr.checkpoint, teacher, robot, motions, false));
  const std::vector<RolloutTrace> student_rollouts = RolloutCheckpoint(sr.checkpoint, student, robot, motions, true);
  const EvalMetrics se = ComputeMetrics(student_rollouts);
  const Checkpoint d = DeployableSubset(ReadCheckpoint(sr.checkpoint), sr.checkpoint);
  ExportDeployablePolicy(run + "/student.policy", d.manifest, d.tensors);
  // The student's rollouts, for `heft view` (reference and robot side by side).
  const std::string recording = run + "/eval_student";
  WriteRecording(recording, {robot->name(), fs::absolute(lib_dir).lexically_normal().string(), "all"},
                 student_rollouts);
  std::printf("\nHEFT demo (%s, %zu clips, trained under loads up to %g kg, evaluated without one; MPJPE "
              "root-relative, world-frame in brackets):\n",
              robot->name().c_str(), motions->size(), o.payload_cap_kg);
  std::printf("  teacher: %.2fM frames, success %.1f%% (%d/%d), MPJPE %.3f m [%.3f m], e_XY %.2f m\n",
              tr.frames / 1e6, 100.0 * te.success, te.successes, te.rollouts, te.mpjpe_local_m, te.mpjpe_m,
              te.final_xy_error_m);
  std::printf("  student: success %.1f%% (%d/%d), MPJPE %.3f m [%.3f m], e_XY %.2f m\n", 100.0 * se.success,
              se.successes, se.rollouts, se.mpjpe_local_m, se.mpjpe_m, se.final_xy_error_m);
  std::printf("  deployable student + adapter: %s/student.policy\n  TensorBoard logs: %s/tensorboard\n", run.c_str(),
              run.c_str());
  std::printf("  watch the student's rollouts: build/bin/heft view %s [--clip NAME]\n", recording.c_str());
  return 0;
}

}  // namespace heft::cli
