// `heft bench solver`: MuJoCo's constraint solvers compared on the same
// action sequences, against a converged reference.
//
// The actions: the reference follower under the standby gains (PD to each
// clip's joints at every control step, the env's implicit damping), on a
// standing, a walking and a squatting clip, each with no load and with
// --payload-kg split between the wrists (straight down, as the env applies
// it). The solvers: PGS with 50 iterations (the L7 model file's solver
// before it moved to Newton, and the paper configs' still), Newton at
// MuJoCo's default tolerance (1e-8, 100 iterations), and the reference:
// Newton at tolerance 1e-10, 100 iterations.
//
// Two comparisons per solver and case, up to the reference's fall (a PD
// follower does not balance a walk; after a fall the rollouts compare a
// robot on the floor):
//   one step: from every state of the reference's rollout, one control step
//     with the solver (the same warm start, qacc_warmstart, as the
//     reference had there), against the reference's next state: root and
//     mean keypoint position error; and the feet's total contact normal
//     force of the first physics step's solve, at exactly the reference's
//     state, against the reference's own (the solvers' outputs before any
//     integration);
//   rollout: the whole sequence from the same start, keypoint error against
//     the reference's rollout over the first second and over the horizon.
// Cost: microseconds of mj_step per physics step in the solver's rollout,
// the best of three passes, and its mean solver iterations per step (the
// reference's too, to show it converged).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "apps/heft/commands.h"
#include "heft/common/error.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/procedural.h"
#include "apps/heft/joint_pd.h"
#include "heft/robot/robot_state.h"
#include "heft/sim/env_config.h"

namespace heft::cli {
namespace {

using Clock = std::chrono::steady_clock;

struct SolverSpec {
  std::string name;
  config::PhysicsConfig physics;
};

// One physics state, enough to restart a step from it exactly.
struct State {
  std::vector<double> qpos, qvel, qacc_warmstart;
};

class Sim {
 public:
  Sim(const RobotModel& robot, const config::PhysicsConfig& physics, double physics_dt, int substeps, double payload_kg)
      : robot_(robot), substeps_(substeps), payload_kg_(payload_kg) {
    model_ = mj_copyModel(nullptr, robot.model());
    model_->opt.timestep = physics_dt;
    ApplyPhysicsConfig(physics, model_);
    pd_ = std::make_unique<JointPd>(robot, /*standby=*/true, /*implicit=*/true, model_);
    data_ = mj_makeData(model_);
  }
  ~Sim() {
    mj_deleteData(data_);
    mj_deleteModel(model_);
  }
  Sim(const Sim&) = delete;
  Sim& operator=(const Sim&) = delete;

  void Start(const Clip& clip) {
    mj_resetData(model_, data_);
    const FrameView f = ClipFrame(clip, 0);
    WriteRobotQpos(robot_, f.root_pos, f.root_quat, f.joint_pos, data_);
    mj_forward(model_, data_);
  }
  State Save() const {
    State s;
    s.qpos.assign(data_->qpos, data_->qpos + model_->nq);
    s.qvel.assign(data_->qvel, data_->qvel + model_->nv);
    s.qacc_warmstart.assign(data_->qacc_warmstart, data_->qacc_warmstart + model_->nv);
    return s;
  }
  // The state `s` with its warm start (positions computed; mj_step runs
  // the rest, so nothing here solves the constraints or moves the warm start).
  void Load(const State& s) {
    std::copy(s.qpos.begin(), s.qpos.end(), data_->qpos);
    std::copy(s.qvel.begin(), s.qvel.end(), data_->qvel);
    std::copy(s.qacc_warmstart.begin(), s.qacc_warmstart.end(), data_->qacc_warmstart);
    mj_kinematics(model_, data_);
  }
  // One control step toward `target` joints; returns seconds in mj_step.
  double ControlStep(const double* target) {
    double stepping = 0;
    for (int t = 0; t < substeps_; ++t) {
      pd_->Apply(target, data_);
      for (int side = 0; side < 2; ++side) {
        double* xf = data_->xfrc_applied + 6 * robot_.payload_body_ids()[side];
        std::fill(xf, xf + 6, 0.0);
        xf[2] = -0.5 * payload_kg_ * 9.81;
      }
      const auto t0 = Clock::now();
      mj_step(model_, data_);
      stepping += std::chrono::duration<double>(Clock::now() - t0).count();
      iterations_ += data_->solver_iter;
      ++steps_;
      if (t == 0) foot_force_ = FootForce();  // the solve at the control step's own state
    }
    mj_kinematics(model_, data_);  // body positions of the new state
    return stepping;
  }
  double RootError(const Sim& o) const { return Distance(robot_.root_body_id(), o); }
  double KeypointError(const Sim& o) const {
    double e = 0;
    for (int b : robot_.keypoint_body_ids()) e += Distance(b, o);
    return e / robot_.keypoint_body_ids().size();
  }
  double root_height() const { return data_->xpos[3 * robot_.root_body_id() + 2]; }
  double foot_force() const { return foot_force_; }
  // Mean solver iterations per physics step so far.
  double mean_iterations() const { return steps_ > 0 ? static_cast<double>(iterations_) / steps_ : 0.0; }
  const mjModel* model() const { return model_; }

 private:
  // The feet's total contact normal force of the last solve.
  double FootForce() const {
    double total = 0;
    const auto& feet = robot_.foot_body_ids();
    for (int i = 0; i < data_->ncon; ++i) {
      const mjContact& c = data_->contact[i];
      const int b1 = model_->geom_bodyid[c.geom1], b2 = model_->geom_bodyid[c.geom2];
      if (std::find(feet.begin(), feet.end(), b1) == feet.end() && std::find(feet.begin(), feet.end(), b2) == feet.end()) {
        continue;
      }
      mjtNum f[6];
      mj_contactForce(model_, data_, i, f);
      total += f[0];
    }
    return total;
  }
  double Distance(int body, const Sim& o) const {
    double s = 0;
    for (int k = 0; k < 3; ++k) {
      const double d = data_->xpos[3 * body + k] - o.data_->xpos[3 * body + k];
      s += d * d;
    }
    return std::sqrt(s);
  }
  const RobotModel& robot_;
  const int substeps_;
  const double payload_kg_;
  mjModel* model_ = nullptr;
  mjData* data_ = nullptr;
  std::unique_ptr<JointPd> pd_;
  double foot_force_ = 0;
  long long iterations_ = 0, steps_ = 0;
};

struct CaseResult {
  double onestep_root_mm = 0, onestep_keypoint_mm = 0, onestep_keypoint_max_mm = 0, onestep_force_n = 0;
  double rollout_1s_mm = 0, rollout_mm = 0, us_per_step = 0, iterations = 0;
};

std::vector<double> Targets(const Clip& clip, int step) {
  const FrameView f = ClipFrame(clip, std::min(step, clip.num_frames - 1));
  return std::vector<double>(f.joint_pos, f.joint_pos + clip.num_joints());
}

}  // namespace

int BenchSolver(const BenchSolverOptions& o) {
  auto robot = RobotModel::Load(RobotSpecPath(o.robot));
  const config::EnvConfig env = EnvConfigFor(o.robot, *robot);
  const int substeps = SubstepsPerControlStep(env);
  if (!(o.seconds > 0) || o.seconds > 600) ThrowError("bench solver: --seconds {}: expected (0, 600]", o.seconds);
  if (!(o.payload_kg >= 0) || o.payload_kg > 200) {
    ThrowError("bench solver: --payload-kg {}: expected 0..200 (total, split between the wrists)", o.payload_kg);
  }
  const mjOption& file = robot->model()->opt;
  const char* file_solver = file.solver == mjSOL_PGS ? "PGS" : file.solver == mjSOL_CG ? "CG" : "Newton";
  std::vector<SolverSpec> solvers(2);
  solvers[0].name = "PGS (50 it, tol 1e-8)";
  solvers[0].physics.set_solver(config::PhysicsConfig::PGS);
  solvers[0].physics.set_iterations(50);
  solvers[0].physics.set_tolerance(1e-8);
  solvers[1].name = "Newton (100 it, tol 1e-8)";
  solvers[1].physics.set_solver(config::PhysicsConfig::NEWTON);
  solvers[1].physics.set_iterations(100);
  solvers[1].physics.set_tolerance(1e-8);
  config::PhysicsConfig reference;
  reference.set_solver(config::PhysicsConfig::NEWTON);
  reference.set_iterations(100);
  reference.set_tolerance(1e-10);

  struct Case {
    std::string name;
    Clip clip;
  };
  const double secs = o.seconds;
  std::vector<Case> clips;
  clips.push_back({"standing", MakeStandingClip(*robot, secs)});
  auto walk = SlowWalkSpecs(1, 3)[0];
  walk.duration_s = secs;
  clips.push_back({"walk", GenerateMotion(*robot, walk)});
  clips.push_back({"squat", MakeSquatSwayClip(*robot, secs)});
  const int steps = static_cast<int>(std::lround(secs / env.control_dt()));
  const int steps_1s = static_cast<int>(std::lround(1.0 / env.control_dt()));
  std::vector<double> loads{0.0};
  if (o.payload_kg > 0) loads.push_back(o.payload_kg);

  std::printf("bench solver: %s (its model file: %s, %d iterations), %d control steps of %.3f s (%d physics steps "
              "each), standby-gain PD to each clip's joints, up to the reference's fall; against Newton at "
              "tolerance 1e-10, 100 iterations. Errors in mm.\n",
              robot->name().c_str(), file_solver, file.iterations, steps, env.control_dt(), substeps);
  std::printf("%-9s %4s %-26s %12s %12s %12s %12s %12s %12s %8s %6s\n", "clip", "kg", "solver", "1-step root",
              "1-step keypt", "(max)", "1-step force", "rollout 1 s", "rollout", "us/step", "iters");
  std::vector<std::vector<CaseResult>> all(solvers.size());
  for (const auto& c : clips) {
    for (double kg : loads) {
      // The reference rollout: its states and its first solve's foot force
      // at each control step, up to its fall.
      Sim ref(*robot, reference, env.physics_dt(), substeps, kg);
      ref.Start(c.clip);
      std::vector<State> states{ref.Save()};
      std::vector<double> ref_force;
      int horizon = steps;
      for (int k = 0; k < steps; ++k) {
        ref.ControlStep(Targets(c.clip, k + 1).data());
        states.push_back(ref.Save());
        ref_force.push_back(ref.foot_force());
        if (ref.root_height() < 0.5 * ClipFrame(c.clip, 0).root_pos[2]) {
          horizon = k + 1;
          break;
        }
      }
      const int first_second = std::min(steps_1s, horizon);
      std::printf("%-9s %4.0f reference: %.1f iterations per step%s\n", c.name.c_str(), kg, ref.mean_iterations(),
                  horizon < steps ? fmt::format("; falls at {:.2f} s, compared up to there", horizon * env.control_dt())
                                        .c_str()
                                  : "");
      for (size_t s = 0; s < solvers.size(); ++s) {
        CaseResult r;
        Sim sim(*robot, solvers[s].physics, env.physics_dt(), substeps, kg);
        Sim truth(*robot, reference, env.physics_dt(), substeps, kg);
        sim.Start(c.clip);
        truth.Start(c.clip);
        for (int k = 0; k < horizon; ++k) {
          sim.Load(states[k]);
          truth.Load(states[k + 1]);
          sim.ControlStep(Targets(c.clip, k + 1).data());
          r.onestep_root_mm += 1e3 * sim.RootError(truth) / horizon;
          const double kpe = 1e3 * sim.KeypointError(truth);
          r.onestep_keypoint_mm += kpe / horizon;
          r.onestep_keypoint_max_mm = std::max(r.onestep_keypoint_max_mm, kpe);
          r.onestep_force_n += std::abs(sim.foot_force() - ref_force[k]) / horizon;
        }
        // Rollouts: three passes for the cost, the first for the errors.
        double best = 1e30;
        for (int pass = 0; pass < 3; ++pass) {
          sim.Start(c.clip);
          truth.Start(c.clip);
          double stepping = 0, err = 0, err_1s = 0;
          for (int k = 0; k < horizon; ++k) {
            stepping += sim.ControlStep(Targets(c.clip, k + 1).data());
            if (pass == 0) {
              truth.ControlStep(Targets(c.clip, k + 1).data());
              const double e = 1e3 * sim.KeypointError(truth);
              err += e / horizon;
              if (k < first_second) err_1s += e / first_second;
            }
          }
          if (pass == 0) {
            r.rollout_mm = err;
            r.rollout_1s_mm = err_1s;
            r.iterations = sim.mean_iterations();
          }
          best = std::min(best, stepping);
        }
        r.us_per_step = 1e6 * best / (static_cast<double>(horizon) * substeps);
        all[s].push_back(r);
        std::printf("%-9s %4.0f %-26s %12.2e %12.2e %12.2e %10.2e N %12.2e %12.2e %8.1f %6.1f\n", c.name.c_str(), kg,
                    solvers[s].name.c_str(), r.onestep_root_mm, r.onestep_keypoint_mm, r.onestep_keypoint_max_mm,
                    r.onestep_force_n, r.rollout_1s_mm, r.rollout_mm, r.us_per_step, r.iterations);
      }
    }
  }
  auto mean = [&](size_t s, double CaseResult::*field) {
    double m = 0;
    for (const auto& r : all[s]) m += r.*field;
    return m / all[s].size();
  };
  std::printf(
      "robot=%s model_solver=%s model_iterations=%d pgs50_onestep_keypoint_mm=%.3e newton_onestep_keypoint_mm=%.3e "
      "pgs50_onestep_force_n=%.3e newton_onestep_force_n=%.3e pgs50_rollout_mm=%.3e newton_rollout_mm=%.3e "
      "pgs50_iterations=%.1f newton_iterations=%.1f pgs50_us_per_step=%.1f newton_us_per_step=%.1f "
      "newton_cost_over_pgs50=%.3f\n",
      robot->name().c_str(), file_solver, file.iterations, mean(0, &CaseResult::onestep_keypoint_mm),
      mean(1, &CaseResult::onestep_keypoint_mm), mean(0, &CaseResult::onestep_force_n),
      mean(1, &CaseResult::onestep_force_n), mean(0, &CaseResult::rollout_mm), mean(1, &CaseResult::rollout_mm),
      mean(0, &CaseResult::iterations), mean(1, &CaseResult::iterations), mean(0, &CaseResult::us_per_step),
      mean(1, &CaseResult::us_per_step), mean(1, &CaseResult::us_per_step) / mean(0, &CaseResult::us_per_step));
  return 0;
}

}  // namespace heft::cli
