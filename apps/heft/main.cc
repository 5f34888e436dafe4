// heft: the command-line tool (simulation demo and benchmarks so far).
#include <cstdio>

#include <CLI/CLI.hpp>

#include "apps/heft/bench_labeler.h"
#include "apps/heft/chaos_commands.h"
#include "apps/heft/cluster_commands.h"
#include "apps/heft/commands.h"
#include "apps/heft/eval_commands.h"
#include "apps/heft/motion_commands.h"
#include "apps/heft/bench_teleop.h"
#include "apps/heft/teleop_commands.h"
#include "apps/heft/train_commands.h"
#include "apps/heft/view_commands.h"
#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/motion.pb.h"

int main(int argc, char** argv) {
  CLI::App app{"heft: heavy-payload humanoid motion tracking (HEFT)"};
  app.require_subcommand(1);

  // heft demo: the embedded job (library, teacher, adapter, student, eval).
  heft::cli::DemoOptions train_demo;
  auto* demo_cmd = app.add_subcommand(
      "demo", "The local training job: motion library, G1 teacher, adapter, student, evaluation");
  demo_cmd->add_option("--robot", train_demo.robot, "g1 or l7")->capture_default_str();
  demo_cmd->add_option("--minutes", train_demo.teacher_minutes, "Teacher training minutes")->capture_default_str();
  demo_cmd->add_option("--adapter-minutes", train_demo.adapter_minutes, "Adapter minutes")->capture_default_str();
  demo_cmd->add_option("--student-minutes", train_demo.student_minutes, "Student minutes")->capture_default_str();
  demo_cmd->add_option("--clips", train_demo.clips, "Procedural clips in the demo library")->capture_default_str();
  demo_cmd->add_option("--payload-cap-kg", train_demo.payload_cap_kg,
                       "Cap of the two-hand training loads (kg; the clips carry no WPC labels)")
      ->capture_default_str()
      ->check(CLI::Range(0.0, 200.0));
  demo_cmd->add_option("--run-dir", train_demo.run_dir, "Output directory (default runs/demo_<robot>)");
  heft::cli::SimDemoOptions demo;
  auto* sim_demo_cmd = demo_cmd->add_subcommand("sim", "Simulation only: G1 and L7 track built-in clips");
  sim_demo_cmd->add_option("--robots", demo.robots, "Comma-separated robots")->capture_default_str();
  sim_demo_cmd->add_option("--seconds", demo.seconds, "Seconds per clip")->capture_default_str();

  heft::cli::TrainOptions train;
  auto* train_cmd = app.add_subcommand("train", "Train one RMA phase (teacher, adapter, student) locally");
  train_cmd->add_option("--config", train.config, "TrainConfig text proto")->required()->check(CLI::ExistingFile);
  train_cmd->add_option("--phase", train.phase, "Override the phase: teacher, adapter or student");
  train_cmd->add_option("--minutes", train.minutes, "Override max_minutes");
  train_cmd->add_option("--set", train.overrides, "TrainConfig override field.path=value (repeatable)");
  std::vector<std::string> checksum_files;
  auto* checksum_cmd = app.add_subcommand("checksum", "CRC-32 and size of files, as a shipped manifest records them");
  std::string checksum_manifest;
  checksum_cmd->add_option("files", checksum_files, "Files")->check(CLI::ExistingFile);
  checksum_cmd->add_option("--manifest", checksum_manifest, "Check every file a shipped manifest.textproto lists")
      ->check(CLI::ExistingFile);
  auto* checkpoint_cmd = app.add_subcommand("checkpoint", "Training checkpoint files");
  checkpoint_cmd->require_subcommand(1);
  std::string slim_in, slim_out;
  auto* slim_cmd =
      checkpoint_cmd->add_subcommand("slim", "Copy a checkpoint without its optimizer state (for shipping or committing)");
  slim_cmd->add_option("checkpoint", slim_in, "Checkpoint")->required()->check(CLI::ExistingFile);
  slim_cmd->add_option("--out", slim_out, "Output checkpoint")->required();
  heft::cli::ExportOptions export_opts;
  auto* export_policy_cmd = app.add_subcommand("export", "Export the deployable student + adapter");
  export_policy_cmd->add_option("--checkpoint", export_opts.checkpoint, "ADAPTER or STUDENT checkpoint, or an export")->required();
  export_policy_cmd->add_option("--out", export_opts.out, "Output .policy file, or .onnx (ONNX, weights in OUT.data)")
      ->required();
  export_policy_cmd->add_option("--format", export_opts.format,
                                "policy (heft's) or onnx (opset 17, with deployment metadata); default: by --out's "
                                "extension");
  export_policy_cmd->add_option("--precision", export_opts.precision,
                                "Weight matrices: fp32, fp16 or int8 (per-row scales); biases and the normalizer stay fp32")
      ->capture_default_str();

  auto* bench = app.add_subcommand("bench", "Benchmarks (each prints key=value as its last line)");
  bench->require_subcommand(1);
  heft::cli::BenchSimOptions bench_sim;
  auto* bench_sim_cmd = bench->add_subcommand("sim", "Batched env vs bare mj_step x substeps");
  bench_sim_cmd->add_option("--robot", bench_sim.robot, "g1, l7 or a RobotSpec path")->capture_default_str();
  bench_sim_cmd->add_option("--envs-per-thread", bench_sim.envs_per_thread, "Envs per thread")->capture_default_str();
  bench_sim_cmd->add_option("--seconds", bench_sim.seconds, "Seconds per measurement")->capture_default_str();
  bench_sim_cmd->add_option("--set", bench_sim.overrides, "EnvConfig override field.path=value (repeatable)");
  heft::cli::BenchSolverOptions bench_solver;
  auto* bench_solver_cmd = bench->add_subcommand(
      "solver", "MuJoCo solvers on the same actions against a converged reference: errors and cost per step");
  bench_solver_cmd->add_option("--robot", bench_solver.robot, "g1, l7 or a RobotSpec path")->capture_default_str();
  bench_solver_cmd->add_option("--seconds", bench_solver.seconds, "Seconds of each clip")->capture_default_str();
  bench_solver_cmd->add_option("--payload-kg", bench_solver.payload_kg, "Total two-hand load of the loaded cases")
      ->capture_default_str();

  heft::cli::BenchMotionOptions bench_motion;
  auto* bench_motion_cmd = bench->add_subcommand("motion", "Retargeting frames/s and library load time");
  bench_motion_cmd->add_option("--robot", bench_motion.robot, "g1 or l7")->capture_default_str();
  bench_motion_cmd->add_option("--clips", bench_motion.clips, "Clips in the generated library (>= 10000)")
      ->capture_default_str();
  bench_motion_cmd->add_option("--dir", bench_motion.dir, "Where to write the library (default: a temp dir)");
  bench_motion_cmd->add_option("--bvh", bench_motion.bvh, "BVH file to retarget (CMU skeleton; default: 131_01 if present)");
  heft::cli::BenchReconstructOptions bench_reconstruct;
  auto* bench_reconstruct_cmd = bench->add_subcommand(
      "reconstruct", "VR artifacts then offline reconstruction: raw vs reconstructed drift and MPJPE per clip group");
  bench_reconstruct_cmd->add_option("--seeds", bench_reconstruct.seeds, "Artifact simulator seeds per clip")
      ->capture_default_str();
  bench_reconstruct_cmd->add_option("--first-seed", bench_reconstruct.first_seed,
                                    "First artifact simulator seed (report on 1-3; the defaults were tuned on 101-110)")
      ->capture_default_str();
  bench_reconstruct_cmd->add_option("--config", bench_reconstruct.config, "ReconstructionConfig text proto");
  bench_reconstruct_cmd->add_option("--procedural", bench_reconstruct.procedural, "Procedural clips per robot")
      ->capture_default_str();
  bench_reconstruct_cmd->add_option("--bvh", bench_reconstruct.bvh,
                                    "Real BVH (CMU skeleton; default: 131_01 if present)");
  bench_reconstruct_cmd->add_flag("--per-clip", bench_reconstruct.per_clip,
                                  "Also print every clip's raw and reconstructed drift and MPJPE");
  bench_reconstruct_cmd->add_option("--latency-frames", bench_reconstruct.latency_frames,
                                    "Latency the reconstruction is given (frames; overrides --config's; -1: --config's "
                                    "if it sets one, else the simulator's; 0: none)")
      ->capture_default_str();
  bench_reconstruct_cmd->add_option("--trace-dir", bench_reconstruct.trace_dir,
                                    "Write each clip's per-frame trace (root xy, correction, anchors) as CSV here");

  heft::cli::BenchLearnerOptions bench_learner;
  auto* bench_learner_cmd = bench->add_subcommand("learner", "PPO update samples/s vs a raw libtorch loop");
  bench_learner_cmd->add_option("--robot", bench_learner.robot, "g1 or l7")->capture_default_str();
  bench_learner_cmd->add_option("--seconds", bench_learner.seconds, "Seconds per side")->capture_default_str();
  bench_learner_cmd->add_flag("--paper-networks", bench_learner.paper_networks, "Use the paper's network sizes");
  heft::cli::BenchLearnOptions bench_learn;
  auto* bench_learn_cmd = bench->add_subcommand("learn", "Train the teacher; held-out success, e_XY, MPJPE, survival; train vs env frames/s");
  bench_learn_cmd->add_option("--robot", bench_learn.robot, "g1 or l7")->capture_default_str();
  bench_learn_cmd->add_option("--minutes", bench_learn.minutes, "Training minutes")->capture_default_str();
  bench_learn_cmd->add_option("--report-minutes", bench_learn.report_minutes, "Evaluate every N minutes")
      ->capture_default_str();
  bench_learn_cmd->add_option("--report-frames", bench_learn.report_frames,
                              "Evaluate every N frames instead (rounded up to whole iterations; 0: by minutes)")
      ->capture_default_str();
  bench_learn_cmd->add_option("--payload-kg", bench_learn.payload_kg, "Payload for the survival check")
      ->capture_default_str();
  bench_learn_cmd->add_option("--config", bench_learn.config, "Teacher config (default configs/train/ROBOT_teacher)");
  bench_learn_cmd->add_option("--frames", bench_learn.max_frames, "Frame budget (0: by --minutes)")
      ->capture_default_str();
  bench_learn_cmd->add_option("--seed", bench_learn.seed, "Training and env seed (0: the config's)")
      ->capture_default_str();
  bench_learn_cmd->add_option("--walks", bench_learn.walks, "Slow walks trained on (and held out); turns: half")
      ->capture_default_str();
  bench_learn_cmd->add_option("--threads", bench_learn.threads, "Env and torch threads (0: the config's)")
      ->capture_default_str();
  bench_learn_cmd->add_option("--env-seconds", bench_learn.env_seconds, "Seconds of the env-alone measurement")
      ->capture_default_str();
  bench_learn_cmd->add_option("--run-dir", bench_learn.run_dir, "Run directory (a given one resumes)");
  bench_learn_cmd->add_option("--mask-privileged", bench_learn.mask_privileged,
                              "Also evaluate the held-out walks with these privileged blocks (root_pos_error, ...) "
                              "hidden from the encoder")
      ->delimiter(',');

  heft::cli::BenchClusterOptions bench_cluster;
  auto* bench_cluster_cmd = bench->add_subcommand(
      "cluster", "Distributed frames/s (1 and 2 workers) vs heft train; DDS transport vs a raw blob loop");
  bench_cluster_cmd->add_option("--config", bench_cluster.config, "ClusterConfig")->capture_default_str();
  bench_cluster_cmd->add_option("--iterations", bench_cluster.iterations, "PPO iterations per run")
      ->capture_default_str();
  bench_cluster_cmd->add_option("--transport-seconds", bench_cluster.transport_seconds, "Seconds per transport loop")
      ->capture_default_str();
  bench_cluster_cmd->add_option("--domain", bench_cluster.domain_id, "DDS domain (uses it and the next three)")
      ->capture_default_str();

  heft::cli::BenchLabelerOptions bench_labeler;
  auto* bench_labeler_cmd = bench->add_subcommand(
      "labeler", "WPC farm windows per core-second vs raw expert rollouts; linear vs bisection rollouts");
  bench_labeler_cmd->add_option("--clips", bench_labeler.clips, "Procedural clips to label")->capture_default_str();
  bench_labeler_cmd->add_option("--large-clips", bench_labeler.large_clips, "Clips of the second, larger farm job (0 = none)")
      ->capture_default_str();
  bench_labeler_cmd->add_option("--workers", bench_labeler.workers, "Farm workers")->capture_default_str();
  bench_labeler_cmd->add_option("--domain", bench_labeler.domain_id, "DDS domain")->capture_default_str();
  heft::cli::BenchTeleopOptions bench_teleop;
  auto* bench_teleop_cmd = bench->add_subcommand(
      "teleop", "Gateway compute per tick (paper-size student) vs bare inference; VR->command over LCM; jitter");
  bench_teleop_cmd->add_option("--robot", bench_teleop.robot, "l7 or g1")->capture_default_str();
  bench_teleop_cmd->add_option("--soak-minutes", bench_teleop.soak_minutes,
                               "Only the fault soak: the gateway against heft robot sim under seeded faults")
      ->capture_default_str();
  bench_teleop_cmd->add_option("--seed", bench_teleop.seed, "The soak's fault schedule")->capture_default_str();
  bench_teleop_cmd->add_option("--interface", bench_teleop.interface,
                               "lcm, or unitree: the G1 bridge and the robot's rt/lowcmd over DDS (G1)")
      ->capture_default_str();
  bench_teleop_cmd->add_option("--train-config", bench_teleop.train_config,
                               "Network sizes (default configs/train/<robot>_student_paper.textproto)");
  bench_teleop_cmd->add_option("--ticks", bench_teleop.ticks, "Ticks timed for the compute part")->capture_default_str();
  bench_teleop_cmd->add_option("--seconds", bench_teleop.seconds, "Seconds of the LCM part")->capture_default_str();
  bench_teleop_cmd->add_option("--precision", bench_teleop.precision, "The gateway's weights: fp32, fp16 or int8")
      ->capture_default_str();
  bench_teleop_cmd->add_option("--error-policy", bench_teleop.error_policy,
                               "Trained export for the action-error figures (default models/g1/policies/student.policy)");
  bench_teleop_cmd->add_option("--error-observations", bench_teleop.error_observations,
                               "Observations recorded from its rollouts")
      ->capture_default_str();
  // Hidden: BenchCluster runs it as its transport loop's other process.
  heft::cli::BenchDdsPeerOptions bench_dds_peer;
  auto* bench_dds_peer_cmd = bench->add_subcommand("dds-peer", "One side of bench cluster's DDS transport loop");
  bench_dds_peer_cmd->group("");
  bench_dds_peer_cmd->add_option("--mode", bench_dds_peer.mode, "raw or bus")
      ->check(CLI::IsMember({"raw", "bus"}))
      ->capture_default_str();
  bench_dds_peer_cmd->add_option("--role", bench_dds_peer.role, "reader or writer")
      ->check(CLI::IsMember({"reader", "writer"}))
      ->capture_default_str();
  bench_dds_peer_cmd->add_option("--domain", bench_dds_peer.domain_id, "DDS domain")->capture_default_str();
  bench_dds_peer_cmd->add_option("--seconds", bench_dds_peer.seconds, "Writer's seconds")->capture_default_str();
  bench_dds_peer_cmd->add_option("--bytes", bench_dds_peer.bytes, "Sample bytes (reader: expected, 0: any)")
      ->capture_default_str();
  bench_dds_peer_cmd->add_option("--topic", bench_dds_peer.topic, "Topic")->capture_default_str();

  // heft eval ...
  heft::cli::EvalOptions eval;
  auto* eval_cmd = app.add_subcommand(
      "eval", "Evaluate a policy on D_VR, D_random or D_dynamic over a payload grid (CSV, table, plot)");
  eval_cmd->add_option("--policy", eval.policy, "Training checkpoint (.ckpt), exported .policy, heft's ONNX export, or a peer's ONNX policy (.onnx)");
  eval_cmd->add_option("--robot", eval.robot, "g1 or l7 (must be the policy's)");
  eval_cmd->add_option("--model", eval.model,
                       "Sim-to-sim: also evaluate on this MJCF of the same robot (its joints must be the RobotSpec's; "
                       "its armature and torque limits are used); both results in one table");
  eval_cmd->add_option("--deploy", eval.deploy,
                       "A peer's ONNX policy (--policy PEER.onnx): its deploy.yaml (default: the ONNX metadata)");
  eval_cmd->add_option("--motions", eval.motions, "d_vr, d_random, d_dynamic (under --splits) or a library");
  eval_cmd->add_option("--splits", eval.splits, "Where the named splits are (default runs/<robot>/splits)");
  eval_cmd->add_option("--payload", eval.payload, "Total two-hand load grid low:high:step in kg, 0..60")
      ->capture_default_str();
  eval_cmd->add_option("--rollouts", eval.rollouts, "Rollouts per segment")->capture_default_str();
  eval_cmd->add_option("--segment-s", eval.segment_s, "Cut clips into segments of S seconds (0 = whole clips)")
      ->capture_default_str();
  eval_cmd->add_option("--out", eval.out, "Output directory (default runs/eval/<label>_<split>)");
  eval_cmd->add_option("--label", eval.label, "Policy name in tables and plots (default: the file's stem)");
  eval_cmd->add_option("--split-name", eval.split_name,
                       "The split's name in tables and plots (default: --motions's name or the library's folder)");
  eval_cmd->add_option("--threads", eval.threads, "Simulation (and torch) threads")->capture_default_str();
  eval_cmd->add_flag("--noise", eval.noise, "Keep observation noise on");
  eval_cmd->add_flag("--randomize", eval.randomize, "Keep domain randomization on");
  eval_cmd->add_flag("--record", eval.record, "Record every rollout's qpos and wrist loads for `heft view RUN`");
  eval_cmd->add_option("--seed", eval.seed, "Seed")->capture_default_str();
  eval_cmd->add_option("--mask-privileged", eval.mask_privileged,
                       "Teacher checkpoints: privileged blocks (root_pos_error, root_lin_vel, ...) held at their "
                       "training mean")
      ->delimiter(',');
  heft::cli::EvalCompareOptions eval_compare;
  auto* eval_compare_cmd = eval_cmd->add_subcommand("compare", "Runs side by side: one table and one payload plot");
  eval_compare_cmd->add_option("runs", eval_compare.runs, "Run directories (or eval.csv files)")->required();
  eval_compare_cmd->add_option("--out", eval_compare.out, "Output directory (default runs/eval/compare)");

  // heft cluster ...
  auto* cluster = app.add_subcommand("cluster", "The distributed actor-learner on this machine");
  cluster->require_subcommand(1);
  heft::cli::ClusterUpOptions cluster_up;
  auto* cluster_up_cmd = cluster->add_subcommand("up", "Launch param_server, learner and N rollout workers");
  cluster_up_cmd->add_option("--config", cluster_up.config, "ClusterConfig")->capture_default_str();
  cluster_up_cmd->add_option("--workers", cluster_up.workers, "Rollout workers (default: the config's)");
  cluster_up_cmd->add_option("--status-every", cluster_up.status_every_s, "Print the status table every N s (0: never)")
      ->capture_default_str();
  cluster_up_cmd->add_flag("!--no-restart", cluster_up.restart_workers, "Do not restart workers that die");
  heft::cli::ClusterStatusOptions cluster_status;
  auto* cluster_status_cmd = cluster->add_subcommand("status", "Each service's state, version, lag, frames/s, last beat");
  cluster_status_cmd->add_option("--config", cluster_status.config, "ClusterConfig (for the DDS domain)")
      ->capture_default_str();
  cluster_status_cmd->add_option("--wait", cluster_status.wait_s, "Seconds to listen")->capture_default_str();

  // heft motion ...
  auto* motion = app.add_subcommand("motion", "Motion data: import, retarget, pair, reconstruct, generate, split, merge");
  motion->require_subcommand(1);
  heft::cli::MotionImportOptions imp;
  auto* import_cmd = motion->add_subcommand("import", "Import .bvh (retargeted), .csv or .npz files into a library");
  import_cmd->add_option("files", imp.files, "Motion files")->required()->check(CLI::ExistingFile);
  import_cmd->add_option("--robot", imp.robot, "g1 or l7")->capture_default_str();
  import_cmd->add_option("--out", imp.out, "Library directory to write")->required();
  import_cmd->add_flag("--overwrite", imp.overwrite, "Replace an existing library");
  import_cmd->add_option("--retarget-config", imp.retarget_config, "RetargetConfig for BVH files");
  import_cmd->add_option("--unit-scale", imp.unit_scale, "BVH metres per unit (0 = from the skeleton)");
  import_cmd->add_option("--csv-config", imp.csv_config, "CsvImportConfig text proto");
  import_cmd->add_option("--csv-fps", imp.csv_fps, "CSV frame rate (overrides the config)");
  heft::cli::MotionImportOptions ret;
  auto* retarget_cmd = motion->add_subcommand("retarget", "Retarget BVH files to a robot and print the quality");
  retarget_cmd->add_option("files", ret.files, "BVH files")->required()->check(CLI::ExistingFile);
  retarget_cmd->add_option("--robot", ret.robot, "g1 or l7")->capture_default_str();
  retarget_cmd->add_option("--out", ret.out, "Library directory to write")->required();
  retarget_cmd->add_flag("--overwrite", ret.overwrite, "Replace an existing library");
  retarget_cmd->add_option("--config", ret.retarget_config, "RetargetConfig (default: the map in configs/retarget/ that fits the BVH's skeleton)");
  retarget_cmd->add_option("--unit-scale", ret.unit_scale, "BVH metres per unit (0 = from the skeleton)");
  heft::cli::MotionPairOptions pair;
  auto* pair_cmd = motion->add_subcommand("pair", "Make raw VR-like streams for a clean library (paired library)");
  pair_cmd->add_option("--in", pair.in, "Clean library")->required();
  pair_cmd->add_option("--out", pair.out, "Paired library to write")->required();
  pair_cmd->add_option("--vr-config", pair.vr_config, "VrArtifactConfig text proto");
  pair_cmd->add_option("--seed", pair.seed, "Seed")->capture_default_str();
  pair_cmd->add_flag("--overwrite", pair.overwrite, "Replace an existing library");
  heft::cli::MotionReconstructOptions rec;
  auto* rec_cmd = motion->add_subcommand("reconstruct", "Offline cleanup of raw streams into clean ones");
  rec_cmd->add_option("--in", rec.in, "Library with raw streams")->required();
  rec_cmd->add_option("--out", rec.out, "Library to write (reconstructed clean + raw)")->required();
  rec_cmd->add_option("--config", rec.config, "ReconstructionConfig text proto");
  rec_cmd->add_option("--latency-frames", rec.latency_frames,
                      "The VR rig's measured latency in frames at the clip's rate (overrides the config's "
                      "latency_frames; -1: the config's; heft motion pair's default delay is " +
                          std::to_string(heft::config::VrArtifactConfig().latency_frames()) + ")")
      ->capture_default_str();
  rec_cmd->add_flag("--overwrite", rec.overwrite, "Replace an existing library");
  heft::cli::MotionGenerateOptions gen;
  auto* gen_cmd = motion->add_subcommand("generate", "Procedural walks, turns, squats, arm swings, reaches, lifts");
  gen_cmd->add_option("--robot", gen.robot, "g1 or l7")->capture_default_str();
  gen_cmd->add_option("--out", gen.out, "Library directory to write")->required();
  gen_cmd->add_option("--count", gen.count, "Number of clips")->capture_default_str();
  gen_cmd->add_option("--seed", gen.seed, "Seed")->capture_default_str();
  gen_cmd->add_flag("--slow-walks", gen.slow_walks, "Only slow forward walks (0.2-0.4 m/s)");
  gen_cmd->add_flag("--stratified", gen.stratified,
                    "Every kind in turn (11: walks forward, backward, sideways, diagonal, walking turns, turns, squats, "
                    "arm swings, reaches, lifts, standing) instead of by its share");
  gen_cmd->add_flag("--overwrite", gen.overwrite, "Replace an existing library");
  heft::cli::MotionSplitOptions split;
  auto* split_cmd = motion->add_subcommand("split", "D_dynamic (Appendix A score), D_random, and the train rest");
  split_cmd->add_option("--in", split.in, "Library")->required();
  split_cmd->add_option("--out", split.out, "Directory for train/, d_dynamic/, d_random/")->required();
  split_cmd->add_option("--dynamic-k", split.dynamic_k, "Top-K clips by dynamic score")->capture_default_str();
  split_cmd->add_option("--random-n", split.random_n, "Uniformly sampled held-out clips")->capture_default_str();
  split_cmd->add_option("--seed", split.seed, "Seed for D_random")->capture_default_str();
  split_cmd->add_flag("--overwrite", split.overwrite, "Replace existing libraries");
  heft::cli::MotionMergeOptions merge;
  auto* merge_cmd = motion->add_subcommand("merge", "Copy the clips of several libraries into one");
  merge_cmd->add_option("libraries", merge.in, "Input libraries (same robot, fps, joints)")->required();
  merge_cmd->add_option("--out", merge.out, "Library directory to write")->required();
  merge_cmd->add_flag("--overwrite", merge.overwrite, "Replace an existing library");
  merge_cmd->add_option("--split", merge.split, "Label every clip with this split (default: keep each clip's)");
  std::string stats_lib;
  auto* stats_cmd = motion->add_subcommand("stats", "Clip counts, hours, splits of a library");
  stats_cmd->add_option("library", stats_lib, "Library directory")->required();
  std::string inspect_path, inspect_clip, inspect_robot = "g1";
  auto* inspect_cmd = motion->add_subcommand("inspect", "Describe a library, one of its clips, or a .bvh/.npz file");
  inspect_cmd->add_option("path", inspect_path, "Library directory or file")->required();
  inspect_cmd->add_option("--clip", inspect_clip, "Clip name (library)");
  inspect_cmd->add_option("--robot", inspect_robot, "Robot for .npz files")->capture_default_str();
  std::string export_lib, export_clip, export_out;
  auto* export_cmd = motion->add_subcommand("export", "Write one clip as BeyondMimic-style .npz");
  export_cmd->add_option("library", export_lib, "Library directory")->required();
  export_cmd->add_option("--clip", export_clip, "Clip name")->required();
  export_cmd->add_option("--out", export_out, "Output .npz")->required();

  // heft robot sim, heft vr replay: the robot and the VR rig over LCM.
  auto* robot = app.add_subcommand("robot", "The robot over LCM (simulated), and importing a robot's MJCF");
  robot->require_subcommand(1);
  heft::cli::RobotSimOptions robot_sim;
  auto* robot_sim_cmd = robot->add_subcommand(
      "sim", "MuJoCo robot over LCM: robot_state_t at 500 Hz, PD commands, damping watchdog");
  robot_sim_cmd->add_option("--robot", robot_sim.robot, "l7, g1 or a RobotSpec path")->capture_default_str();
  robot_sim_cmd->add_option("--lcm-url", robot_sim.lcm_url,
                            "LCM URL (default $LCM_DEFAULT_URL, else udpm://239.255.76.67:7667?ttl=0)");
  robot_sim_cmd->add_option("--command-timeout-ms", robot_sim.command_timeout_ms,
                            "Damping only after this long without a valid command")
      ->capture_default_str();
  robot_sim_cmd->add_option("--gantry-s", robot_sim.gantry_s, "Elastic band holds the pelvis for this many sim s")
      ->capture_default_str();
  robot_sim_cmd->add_option("--duration", robot_sim.duration_s, "Sim seconds (0 = until SIGINT/SIGTERM)")
      ->capture_default_str();
  robot_sim_cmd->add_option("--interface", robot_sim.interface,
                            "lcm (robot_state_t/robot_command_t) or unitree (a G1's rt/lowstate/rt/lowcmd over DDS)")
      ->capture_default_str();
  robot_sim_cmd->add_option("--dds-interface", robot_sim.dds_interface, "--interface unitree: network interface (lo)");
  robot_sim_cmd->add_option("--dds-domain", robot_sim.dds_domain, "--interface unitree: DDS domain")
      ->capture_default_str();
  robot_sim_cmd->add_option("--dds-peer", robot_sim.dds_peers, "--interface unitree: unicast peer (repeatable)");
  robot_sim_cmd->add_option("--mode-machine", robot_sim.mode_machine, "--interface unitree: LowState_.mode_machine")
      ->capture_default_str();
  std::string import_mjcf, import_out, import_name;
  auto* robot_import_cmd = robot->add_subcommand(
      "import", "A MuJoCo 3.x robot MJCF -> an MJCF MuJoCo 2.2.2 loads and a RobotSpec to fill in");
  robot_import_cmd->add_option("mjcf", import_mjcf, "The robot's MJCF (meshes as STL/OBJ)")->required();
  robot_import_cmd->add_option("--out", import_out, "Output directory")->required();
  robot_import_cmd->add_option("--name", import_name, "Robot name (default: the file's stem)");
  auto* vr = app.add_subcommand("vr", "VR streams over LCM");
  vr->require_subcommand(1);
  heft::cli::VrReplayCliOptions vr_replay;
  auto* vr_replay_cmd = vr->add_subcommand(
      "replay", "Play a motion library clip, an .npz clip or an lcm-logger log as vr_frame_t at its rate");
  vr_replay_cmd->add_option("file", vr_replay.file, "Library directory, .npz or LCM log")->required();
  vr_replay_cmd->add_option("--clip", vr_replay.clip, "Library clip name (default: the first)");
  vr_replay_cmd->add_option("--robot", vr_replay.robot, "Robot (.npz; overrides a library's)");
  vr_replay_cmd->add_flag("--clean", vr_replay.clean, "Library: the clean stream instead of the raw one");
  vr_replay_cmd->add_flag("--three-point", vr_replay.three_point, "Only head and hands (no pelvis, feet)");
  vr_replay_cmd->add_option("--rate", vr_replay.rate, "Playback speed")->capture_default_str();
  vr_replay_cmd->add_flag("--loop", vr_replay.loop, "Loop until SIGINT/SIGTERM");
  vr_replay_cmd->add_option("--lcm-url", vr_replay.lcm_url, "LCM URL (default as heft robot sim)");
  vr_replay_cmd->add_option("--channel", vr_replay.channel, "LCM channel")->capture_default_str();

  // heft teleop mode: an operator's mode request / e-stop to the gateway.
  auto* teleop = app.add_subcommand("teleop", "Talk to a running teleop_gateway over LCM");
  teleop->require_subcommand(1);
  heft::cli::TeleopModeOptions teleop_mode;
  auto* teleop_mode_cmd = teleop->add_subcommand("mode", "Request a mode: passive, standby, policy, damping or estop");
  teleop_mode_cmd->add_option("mode", teleop_mode.mode, "passive | standby | policy | damping | estop")->required();
  teleop_mode_cmd->add_option("--lcm-url", teleop_mode.lcm_url, "LCM URL (default as heft robot sim)");
  teleop_mode_cmd->add_option("--source", teleop_mode.source, "Who asks (logged by the gateway)")
      ->capture_default_str();

  // heft view: reference and rollout side by side in a local web page.
  heft::ViewOptions view;
  auto* view_cmd = app.add_subcommand(
      "view", "Serve a local page (127.0.0.1) that plays a reference clip and a rollout side by side");
  view_cmd->add_option("source", view.source, "Motion library dir, .npz clip, or eval run dir (heft eval --record)")
      ->required();
  view_cmd->add_option("--clip", view.clip, "Library: clip name (default: the first); run: the motion to show");
  view_cmd->add_option("--rollout", view.rollout, "Run: rollout index (default: the first, or the first of --clip)");
  view_cmd->add_option("--caps", view.caps, "WPC caps file (.pb): show the current window's cap");
  view_cmd->add_option("--robot", view.robot, "g1, l7 or a RobotSpec path (default: the library's or run's; npz: g1)");
  view_cmd->add_option("--port", view.port, "Port on 127.0.0.1 (0 = a free one)")->capture_default_str();
  bool no_open = false;
  view_cmd->add_flag("--no-open", no_open, "Do not open a browser");
  view_cmd->add_option("--three-dir", view.three_dir, "three.js (libjs-three) directory")->capture_default_str();

  heft::cli::ChaosOptions chaos;
  auto* chaos_cmd = app.add_subcommand("chaos", "Soak services under seeded faults, checking their invariants");
  chaos_cmd->add_option("what", chaos.what, "labeler, cluster, or all (both at once)")->capture_default_str();
  chaos_cmd->add_option("--minutes", chaos.minutes, "Minutes of faults (then the farm settles)")->capture_default_str();
  chaos_cmd->add_option("--seed", chaos.seed, "Fault schedule seed")->capture_default_str();
  chaos_cmd->add_option("--dir", chaos.dir, "Run folder (default: runs/chaos/WHAT-SEED-TIME)");
  chaos_cmd->add_option("--workers", chaos.workers, "Labeler workers and rollout workers")->capture_default_str();
  chaos_cmd->add_option("--domain", chaos.domain, "DDS domain (loopback)")->capture_default_str();
  chaos_cmd->add_option("--iterations", chaos.iterations,
                        "Cluster: the learner's budget in 64-frame updates (0: 300 per minute of faults)")
      ->capture_default_str();
  bool no_disk_full = false;
  chaos_cmd->add_flag("--no-disk-full", no_disk_full,
                      "Cluster: no full-disk faults (they need a mount namespace of the soak's own, as root)");

  CLI11_PARSE(app, argc, argv);
  view.open_browser = !no_open;
  try {
    if (sim_demo_cmd->parsed()) return heft::cli::SimDemo(demo);
    if (demo_cmd->parsed()) return heft::cli::TrainDemo(train_demo);
    if (train_cmd->parsed()) return heft::cli::TrainCommand(train);
    if (eval_compare_cmd->parsed()) return heft::cli::EvalCompare(eval_compare);
    if (eval_cmd->parsed()) return heft::cli::EvalCommand(eval);
    if (export_policy_cmd->parsed()) return heft::cli::ExportCommand(export_opts);
    if (checksum_cmd->parsed()) return heft::cli::ChecksumCommand(checksum_files, checksum_manifest);
    if (slim_cmd->parsed()) return heft::cli::CheckpointSlimCommand(slim_in, slim_out);
    if (bench_sim_cmd->parsed()) return heft::cli::BenchSim(bench_sim);
    if (bench_solver_cmd->parsed()) return heft::cli::BenchSolver(bench_solver);
    if (bench_learner_cmd->parsed()) return heft::cli::BenchLearner(bench_learner);
    if (bench_learn_cmd->parsed()) {
      bench_learn.minutes_given = bench_learn_cmd->count("--minutes") > 0;
      return heft::cli::BenchLearn(bench_learn);
    }
    if (bench_motion_cmd->parsed()) return heft::cli::BenchMotion(bench_motion);
    if (bench_reconstruct_cmd->parsed()) return heft::cli::BenchReconstruct(bench_reconstruct);
    if (bench_cluster_cmd->parsed()) return heft::cli::BenchCluster(bench_cluster);
    if (bench_labeler_cmd->parsed()) return heft::cli::BenchLabeler(bench_labeler);
    if (chaos_cmd->parsed()) {
      chaos.disk_full = !no_disk_full;
      chaos.argc = argc;
      chaos.argv = argv;
      return heft::cli::ChaosCommand(chaos);
    }
    if (bench_dds_peer_cmd->parsed()) return heft::cli::BenchDdsPeer(bench_dds_peer);
    if (cluster_up_cmd->parsed()) return heft::cli::ClusterUp(cluster_up);
    if (cluster_status_cmd->parsed()) return heft::cli::ClusterStatus(cluster_status);
    if (import_cmd->parsed()) return heft::cli::MotionImport(imp);
    if (retarget_cmd->parsed()) return heft::cli::MotionRetarget(ret);
    if (pair_cmd->parsed()) return heft::cli::MotionPair(pair);
    if (rec_cmd->parsed()) return heft::cli::MotionReconstruct(rec);
    if (gen_cmd->parsed()) return heft::cli::MotionGenerate(gen);
    if (split_cmd->parsed()) return heft::cli::MotionSplit(split);
    if (merge_cmd->parsed()) return heft::cli::MotionMerge(merge);
    if (stats_cmd->parsed()) return heft::cli::MotionStats(stats_lib);
    if (inspect_cmd->parsed()) return heft::cli::MotionInspect(inspect_path, inspect_clip, inspect_robot);
    if (robot_sim_cmd->parsed()) return heft::cli::RobotSim(robot_sim);
    if (robot_import_cmd->parsed()) return heft::cli::RobotImport(import_mjcf, import_out, import_name);
    if (vr_replay_cmd->parsed()) return heft::cli::VrReplay(vr_replay);
    if (teleop_mode_cmd->parsed()) return heft::cli::TeleopMode(teleop_mode);
    if (bench_teleop_cmd->parsed()) return heft::cli::BenchTeleop(bench_teleop, argc, argv);
    if (view_cmd->parsed()) return heft::cli::ViewCommand(view);
    if (export_cmd->parsed()) return heft::cli::MotionExport(export_lib, export_clip, export_out);
  } catch (const heft::Error& e) {
    heft::GetLogger("heft")->error("{}", e.what());
    return 2;
  } catch (const std::exception& e) {
    heft::GetLogger("heft")->critical("unexpected error: {}", e.what());
    return 3;
  }
  return 1;
}
