// `heft eval` and `heft eval compare`: thin wiring of heft/eval.
#include "apps/heft/eval_commands.h"

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <optional>

#include "apps/heft/commands.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/paths.h"
#include "heft/eval/peer_policy.h"
#include "heft/eval/policy.h"
#include "heft/eval/recording.h"
#include "heft/eval/report.h"
#include "heft/eval/sweep.h"
#include "heft/rl/checkpoint.h"
#include "heft/rl/onnx_policy.h"
#include "heft/sim/env_config.h"

namespace heft::cli {
namespace {

namespace fs = std::filesystem;

void WriteReports(const std::string& dir, const std::vector<SweepRow>& rows, const std::string& title) {
  fs::create_directories(dir);
  WriteFileAtomically(dir + "/eval.csv", SweepCsv(rows));
  WriteFileAtomically(dir + "/table.md", ReportMarkdown(rows));
  WriteFileAtomically(dir + "/payload.svg", PayloadSweepSvg(rows, title));
}

}  // namespace

int EvalCommand(const EvalOptions& o) {
  auto log = GetLogger("eval");
  if (o.policy.empty() || o.robot.empty() || o.motions.empty()) {
    ThrowError("heft eval: --policy, --robot and --motions are required (or `heft eval compare RUN...`)");
  }
  if (o.robot != "g1" && o.robot != "l7") ThrowError("--robot '{}': expected g1 or l7", o.robot);
  if (o.rollouts < 1) ThrowError("--rollouts {}: expected >= 1", o.rollouts);
  if (o.threads < 1) ThrowError("--threads {}: expected >= 1", o.threads);
  if (o.segment_s < 0) ThrowError("--segment-s {}: expected >= 0 (0 = whole clips)", o.segment_s);
  // Cheap checks first: the grid and the split, then the policy.
  const std::vector<double> loads = ParsePayloadGrid(o.payload);
  auto robot = RobotModel::Load(RobotSpecPath(o.robot));
  const std::string splits = o.splits.empty() ? SourcePath("runs/" + o.robot + "/splits") : o.splits;
  EvalSplit split = ResolveEvalSplit(o.motions, splits);
  if (!o.split_name.empty() && o.split_name.find_first_of(" \t\r\n/,|\"") != std::string::npos) {
    ThrowError("--split-name '{}': expected a name without spaces, quotes, '/', ',' or '|' (it names CSV rows and "
               "directories)", o.split_name);
  }
  std::unique_ptr<EvalPolicy> policy;
  std::optional<PeerDeployment> peer_deployment;
  if (!o.deploy.empty() || (IsOnnxPath(o.policy) && !IsHeftOnnxExport(o.policy))) {
    // A peer's policy: its observation, gains and action mapping, in heft's
    // tracking env (the paper's terminations).
    if (!IsOnnxPath(o.policy)) ThrowError("--deploy {}: a deploy.yaml goes with a peer's .onnx policy, not {}", o.deploy, o.policy);
    if (!o.mask_privileged.empty()) ThrowError("--mask-privileged: a peer's policy sees no privileged inputs");
    if (o.noise) {
      ThrowError("--noise: heft's observation noise is not applied to a peer's observation (heft builds it from the "
                 "simulator's state)");
    }
    PeerEval peer = LoadPeerEval(o.policy, o.deploy, *robot,
                                 LoadEnvConfig(SourcePath("configs/env/" + o.robot + "_tracking.textproto")));
    robot = peer.robot;
    policy = std::move(peer.policy);
    peer_deployment = std::move(peer.deployment);
  } else {
    policy = LoadEvalPolicy(o.policy, *robot, o.threads, o.mask_privileged);
  }
  // The split's checks go by what --motions names; --split-name only renames it in the reports.
  auto motions = LoadEvalSplit(split, *robot);
  if (policy->kind() == "peer") {
    const double rate = 1.0 / policy->env_config().control_dt();
    for (size_t m = 0; m < motions->size(); ++m) {
      if (std::abs((*motions)[m].clean->fps - rate) > 1e-6) {
        ThrowError("{}: step_dt {} s is {} Hz, but clip '{}' of {} is at {} fps",
                   o.deploy.empty() ? o.policy + " (metadata)" : "--deploy " + o.deploy,
                   policy->env_config().control_dt(), rate, (*motions)[m].clean->name, split.dir, (*motions)[m].clean->fps);
      }
    }
  }
  if (!o.split_name.empty()) split.name = o.split_name;
  if (o.rollouts > 1 && !o.noise && !o.randomize) {
    log->warn("--rollouts {} without --noise or --randomize: the simulation is deterministic, so a segment's "
              "rollouts are identical", o.rollouts);
  }
  std::string label = o.label;
  if (label.empty()) {
    // A masked teacher is another run than the plain one: its own label and directory.
    label = fs::path(o.policy).stem().string();
    for (const std::string& block : o.mask_privileged) label += "_no_" + block;
  }
  const std::string out = o.out.empty() ? SourcePath("runs/eval/" + label + "_" + split.name) : o.out;

  RolloutOptions ro;
  ro.rollouts_per_segment = o.rollouts;
  ro.segment_s = o.segment_s;
  ro.num_threads = o.threads;
  ro.observation_noise = o.noise;
  ro.randomize = o.randomize;
  ro.seed = o.seed;
  config::EnvConfig training = policy->env_config();
  log->info("{} ({} {}) on {} ({} clips) at {} load(s), {} rollout(s) per segment, {} threads", o.policy,
            robot->name(), policy->kind(), split.name, motions->size(), loads.size(), o.rollouts, o.threads);
  // Sim-to-sim: the other model first, so a model that does not fit fails
  // before the long sweep.
  std::shared_ptr<const RobotModel> other;
  std::string other_label;
  if (!o.model.empty()) {
    other = RobotModel::OnOtherMjcf(*robot, o.model);
    // A peer's anchor body must be in the other model too.
    if (peer_deployment) PeerObservation check(other, *peer_deployment);
    other_label = label + "@" + fs::path(o.model).stem().string();
  }
  SweepResult r = RunPayloadSweep(
      training, robot, motions, [&](const VectorEnv& env, float* a) { policy->Act(env, a); }, loads, ro, label,
      split.name, /*keep_rollouts=*/true);
  if (other != nullptr) {
    log->info("sim-to-sim: the same policy on {} ({})", other->mjcf_path(), other_label);
    const SweepResult s = RunPayloadSweep(
        training, other, motions, [&](const VectorEnv& env, float* a) { policy->Act(env, a); }, loads, ro,
        other_label, split.name, /*keep_rollouts=*/false);
    r.rows.insert(r.rows.end(), s.rows.begin(), s.rows.end());
  }
  WriteReports(out, r.rows, robot->name() + " " + label + " on " + split.name);
  WriteFileAtomically(out + "/rollouts.csv", RolloutsCsv(r.rollouts));
  if (o.record) {
    WriteRecording(out, {robot->name(), fs::absolute(split.dir).lexically_normal().string(), split.name}, r.rollouts);
  }
  std::printf("%s\nwrote %s/{eval.csv,rollouts.csv,table.md,payload.svg%s}\n", ReportMarkdown(r.rows).c_str(),
              out.c_str(), o.record ? ",recorded_rollouts.csv,recording.txt" : "");
  return 0;
}

int EvalCompare(const EvalCompareOptions& o) {
  if (o.runs.empty()) ThrowError("heft eval compare: expected one or more RUN directories");
  std::vector<SweepRow> rows;
  std::vector<std::string> labels;
  for (const std::string& run : o.runs) {
    const std::string csv = fs::is_directory(run) ? run + "/eval.csv" : run;
    if (!fs::exists(csv)) ThrowError("heft eval compare: {}: no eval.csv (run `heft eval` first)", csv);
    auto part = ParseSweepCsv(ReadFileBytes(csv), csv);
    if (part.empty()) ThrowError("{}: no rows", csv);
    // Two runs of one label (e.g. the same policy on two splits) stay apart.
    const std::string label = part.front().policy;
    const bool taken = std::find(labels.begin(), labels.end(), label) != labels.end();
    const std::string unique = taken ? label + " (" + fs::path(run).filename().string() + ")" : label;
    labels.push_back(unique);
    for (auto& r : part) {
      if (taken) r.policy = unique;
      rows.push_back(r);
    }
  }
  const std::string out = o.out.empty() ? SourcePath("runs/eval/compare") : o.out;
  WriteReports(out, rows, "payload sweep: " + std::to_string(o.runs.size()) + " runs");
  std::printf("%s\nwrote %s/{eval.csv,table.md,payload.svg}\n", ReportMarkdown(rows).c_str(), out.c_str());
  return 0;
}

}  // namespace heft::cli
