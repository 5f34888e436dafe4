// The simulation metrics of Appendix "Evaluation Protocol", as pure
// functions over recorded rollouts (unit-tested on synthetic trajectories).
//
// A rollout i runs one *segment*: a contiguous piece of one evaluation
// motion (the whole clip unless `heft eval --segment-s` cuts clips into
// pieces), started by reference-state initialization on the segment's first
// frame (t = 0) and asked to track it to the segment's last frame. Its
// requested horizon is H_i control steps. The rollout records frame 0 and
// then one frame per control step that completed without early termination:
// frames t = 1..T_i with T_i = H_i if it completes, T_i < H_i if step
// T_i + 1 terminated (that step's frame, the failed state, is not recorded,
// nor is anything after it). Every quantity is compared with the *clean*
// reference stream S_clean (for D_VR the policy sees S_raw, the metrics use
// the reconstructed S_clean, as PMG's rewards do).
//
// The paper's definitions, and how heft weights each:
//
// - Success, "the fraction of rollouts that complete the requested horizon
//   without early termination: Success = 1/N sum_i 1[complete(i)]". "Success
//   is segment-weighted": every rollout (segment) counts once, however long.
//
// - Final horizontal root error, "start-to-end displacement":
//     e_XY^i = || (p_{i,T} - p_{i,0})_xy - (p^_{i,T} - p^_{i,0})_xy ||_2,
//   with T = T_i, the last recorded frame (a terminated rollout is measured
//   where it was last evaluated; one that terminated on its first step has
//   T_i = 0 and e_XY = 0). Reported as the mean over all N rollouts
//   (segment-weighted: one value per trajectory).
//
// - MPJPE over the J = 13 keypoint bodies:
//     MPJPE = 1 / (sum_i T_i J) * sum_i sum_{t=1}^{T_i} sum_j ||x_itj - x^_itj||_2,
//   frame-weighted over every completed and evaluated frame t = 1..T_i of
//   every rollout, the frames of terminated rollouts before their
//   termination included.
//
// - Root velocity errors in the body frame:
//     e_v = 1 / sum_i T_i * sum_i sum_t || R_it^T v_it - R^_it^T v^_it ||_2,
//     e_w = 1 / sum_i T_i * sum_i sum_t || R_it^T w_it - R^_it^T w^_it ||_2,
//   R the root orientation, v and w the world-frame root linear and angular
//   velocities; the robot's in its own body frame, the reference's in the
//   reference's. Frame-weighted over the same frames as MPJPE.
//
// - Joint acceleration, heft's smoothness figure (not in the paper): the
//   mean |q''| over joints and frames, q'' the second difference of the
//   recorded joint positions over the control period,
//     a_itl = |q_i(t+1)l - 2 q_itl + q_i(t-1)l| / dt^2,  t = 1..T_i - 1,
//   frame-weighted over every rollout, beside the same of the clean
//   reference's joints at those frames. A policy that chatters (a deterministic
//   policy switching its action from one step to the next) shows here long
//   before it falls: the reference's slow walks are near 3 rad/s^2.
#pragma once

#include <string>
#include <vector>

namespace heft {

// One recorded rollout. Per-frame arrays hold frames t = 0..T_i (frame 0 is
// the reset state), all world-frame, quaternions w x y z.
struct RolloutTrace {
  std::string motion;
  int segment = 0;          // index of the segment within its motion
  int repeat = 0;           // which of the segment's rollouts (--rollouts)
  double load_kg = 0;       // total two-hand load
  int horizon = 0;          // H_i: control steps requested
  bool completed = false;   // reached frame H_i with no termination
  int num_keypoints = 0;    // J
  // [T_i + 1][3], [T_i + 1][4], [T_i + 1][3], [T_i + 1][3], [T_i + 1][J][3].
  std::vector<double> root_pos, root_quat, root_lin_vel, root_ang_vel, keypoint_pos;
  // The clean reference at the same frames, same layouts.
  std::vector<double> ref_root_pos, ref_root_quat, ref_root_lin_vel, ref_root_ang_vel, ref_keypoint_pos;
  // For playback (heft view; metrics ignore them), empty or one entry per
  // recorded frame: the clip frame of frame 0 (frame t is start_frame + t),
  // joint positions [T_i + 1][num_joints] (with root_pos/root_quat: the
  // qpos) and the world-frame force on each payload body [T_i + 1][2][3]
  // (left, right).
  int start_frame = 0;
  int num_joints = 0;
  std::vector<double> joint_pos, wrist_force;
  // The clean reference's joint positions at the same frames (empty or
  // [T_i + 1][num_joints]) and the control period (s; 0 = unknown): the
  // joint-acceleration metric needs them.
  std::vector<double> ref_joint_pos;
  double control_dt_s = 0;

  // T_i: recorded frames after frame 0.
  int evaluated_frames() const { return root_pos.empty() ? 0 : static_cast<int>(root_pos.size() / 3) - 1; }
  // Appends one frame (robot, then reference).
  void AddFrame(const double* root_pos, const double* root_quat, const double* root_lin_vel,
                const double* root_ang_vel, const double* keypoint_pos, const double* ref_root_pos,
                const double* ref_root_quat, const double* ref_root_lin_vel, const double* ref_root_ang_vel,
                const double* ref_keypoint_pos);
  // Appends one frame's playback arrays (joint_pos: num_joints values,
  // wrist_force: 6) and, if given, the reference's joint positions.
  void AddPlayback(const double* joint_pos, const double* wrist_force, const double* ref_joint_pos = nullptr);
  // Throws heft::Error naming the motion and array if the arrays disagree
  // in frame count or size (playback arrays: empty or every frame), or
  // frame 0 is missing.
  void Validate() const;
};

// Per-rollout sums, before any weighting.
struct RolloutSums {
  int frames = 0;                // T_i
  double keypoint_error_sum = 0; // sum_t sum_j ||x - x^||
  double local_keypoint_error_sum = 0;  // sum_t sum_j ||R^T (x - p) - R^^T (x^ - p^)||
  double lin_vel_error_sum = 0;  // sum_t ||R^T v - R^^T v^||
  double ang_vel_error_sum = 0;  // sum_t ||R^T w - R^^T w^||
  double final_xy_error = 0;     // e_XY^i
  // sum_t sum_l |q''| of the robot and of the reference, over
  // joint_acc_terms (t, l) pairs; 0 terms without joint positions or dt.
  double joint_acc_sum = 0, ref_joint_acc_sum = 0;
  long long joint_acc_terms = 0, ref_joint_acc_terms = 0;
};
RolloutSums SumRollout(const RolloutTrace& rollout);

// A joint-acceleration sum over its terms: the mean, or -1 (not measured)
// with no terms.
double MeanJointAcc(double sum, long long terms);

// e_XY^i alone.
double FinalRootErrorXy(const RolloutTrace& rollout);

// The reported metrics of a set of rollouts (the weighting above).
struct EvalMetrics {
  int rollouts = 0;            // N
  int successes = 0;
  double success = 0;          // successes / N (segment-weighted)
  double final_xy_error_m = 0; // mean e_XY^i over the N rollouts
  double mpjpe_m = 0;          // frame-weighted
  // The same over root-relative keypoints (each in its own root frame), a
  // reading that leaves root drift to e_XY; heft's addition, reported next
  // to the paper's MPJPE.
  double mpjpe_local_m = 0;
  double root_lin_vel_error_mps = 0;
  double root_ang_vel_error_radps = 0;
  long long frames = 0;        // sum_i T_i
  // Mean |q''| (rad/s^2) of the robot's joints and of the clean reference's
  // at the same frames; -1 where not measured (rollouts without joint
  // positions or control period, or rows of an older eval.csv).
  double joint_acc_radps2 = -1;
  double ref_joint_acc_radps2 = -1;
};
// Every rollout is validated first (heft::Error on a malformed one). An
// empty set gives all zeros (the joint accelerations -1: not measured).
EvalMetrics ComputeMetrics(const std::vector<RolloutTrace>& rollouts);

}  // namespace heft
