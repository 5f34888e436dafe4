// `heft bench teleop --soak-minutes M`: the gateway at 50 Hz against `heft
// robot sim` (its own process, on its band) under a seeded schedule of
// faults, in the benchmark's own network namespace. The bench plays the VR
// rig and the operator, and injects:
//   - VR dropouts of 50-500 ms: a stale-VR event once the gap passes
//     stale_vr_ms (none below it), POLICY kept (the hold is 0.5 s);
//   - robot-state dropouts (the sim stopped for 5-15 ms or 120-300 ms):
//     DAMPING once the gap passes stale_state_ms, none below it (judged by
//     the gap this process saw, with a band either side where both are
//     right);
//   - NaN VR frames: each rejected, the mode kept;
//   - commands with a bad CRC injected on the robot's channel: every one
//     dropped by the robot;
//   - e-stops at random ticks: a damping command within a tick;
//   - mode requests out of order (a used seq): rejected, the mode kept.
// After a fault that damps, it recovers as an operator would (PASSIVE,
// STANDBY, POLICY). Every command the gateway sends is checked: a valid
// CRC, values in range, q_des inside the joint range where kp > 0, no
// feed-forward torque, and no PD command while the robot state is stale.
// A response that comes, but after its budget plus a margin for a loaded
// machine, is "late"; one that never comes, or a response where none is
// due, is "wrong". Exits 1 on any wrong response or command violation.
#pragma once

#include "apps/heft/bench_teleop.h"

namespace heft::cli {

// Runs inside the benchmark's own network namespace (BenchTeleop re-execs).
int TeleopSoak(const BenchTeleopOptions& options);

}  // namespace heft::cli
