// `heft eval --record`: the recorded rollouts a run keeps for playback in
// `heft view RUN`. Two files in the run directory:
//   recording.txt          key=value lines: robot, motions (the library
//                          directory of the reference clips), split;
//   recorded_rollouts.csv  one row per recorded frame: rollout index,
//                          motion, segment, repeat, load_kg, start_frame,
//                          horizon, completed, frame, root pose (x y z,
//                          w x y z), the force on each payload body (left
//                          xyz, right xyz), then the joint positions
//                          j0..j{J-1}.
#pragma once

#include <string>
#include <vector>

#include "heft/eval/metrics.h"

namespace heft {

struct RecordingManifest {
  std::string robot;
  std::string motions;  // library directory
  std::string split;
};

// The recorded_rollouts.csv text. Throws heft::Error naming the rollout if a
// rollout has no playback arrays (joint_pos, wrist_force) or a motion name
// holds a comma, quote or newline.
std::string RecordedRolloutsCsv(const std::vector<RolloutTrace>& rollouts);

// Parses RecordedRolloutsCsv text into traces with root_pos, root_quat,
// joint_pos and wrist_force filled (the metric arrays stay empty). Throws
// heft::Error naming `source` and the line on a bad header, a wrong field
// count, a field that does not parse, or frames out of order.
std::vector<RolloutTrace> ParseRecordedRollouts(const std::string& text, const std::string& source);

std::string RecordingManifestText(const RecordingManifest& manifest);
// Throws heft::Error naming `source` on an unknown key, a line without '=',
// or a missing robot or motions.
RecordingManifest ParseRecordingManifest(const std::string& text, const std::string& source);

// Writes both files into `dir` (created). Throws heft::Error naming the path.
void WriteRecording(const std::string& dir, const RecordingManifest& manifest,
                    const std::vector<RolloutTrace>& rollouts);

}  // namespace heft
