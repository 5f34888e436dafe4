// `heft eval`'s outputs, written by hand (no plotting library):
//   eval.csv      one row per (policy, split, load): the SweepRow metrics
//                 (the paper's, root-relative MPJPE, and the joint
//                 acceleration beside the reference's; an eval.csv written
//                 before those two columns still reads);
//   rollouts.csv  one row per rollout: horizon, frames, completed, e_XY and
//                 its own frame means (for finding the clips that fail);
//   table.md      the paper's Table "No-payload evaluation on D_dynamic"
//                 layout (Policy, Success, MPJPE, Root Vel Error, Root
//                 Angvel Error; best of each column in bold), then every
//                 metric per load;
//   payload.svg   the paper's payload figure: success, MPJPE and the root
//                 velocity errors against total load, one series per policy.
// `heft eval compare` reads eval.csv files back and writes the last two for
// several runs side by side.
#pragma once

#include <string>
#include <vector>

#include "heft/eval/metrics.h"
#include "heft/eval/sweep.h"

namespace heft {

// The eval.csv text: a header line, then one line per row. Throws
// heft::Error if a label holds a comma, quote or newline.
std::string SweepCsv(const std::vector<SweepRow>& rows);
// Parses SweepCsv text. Throws heft::Error naming `source` and the line on
// a wrong header, a wrong field count or a field that does not parse.
std::vector<SweepRow> ParseSweepCsv(const std::string& text, const std::string& source);

// The rollouts.csv text (each rollout's own frame means, unweighted).
std::string RolloutsCsv(const std::vector<RolloutTrace>& rollouts);

// The paper-layout table of `rows` at `load_kg` (rows at other loads are
// left out), one line per row, titled with the split and load. Columns:
// Policy | Success ↑ | MPJPE (m) ↓ | Root Vel Error (m/s) ↓ | Root Angvel
// Error (rad/s) ↓; the best value of each column is bold when there are
// several rows.
std::string PaperTableMarkdown(const std::vector<SweepRow>& rows, double load_kg);
// Every metric of every row, by policy then load.
std::string AllMetricsMarkdown(const std::vector<SweepRow>& rows);
// table.md: PaperTableMarkdown at 0 kg (or the smallest load every policy
// has), then AllMetricsMarkdown.
std::string ReportMarkdown(const std::vector<SweepRow>& rows);

// The payload figure: four panels (class="panel", data-metric = success,
// mpjpe_m, root_lin_vel_error_mps, root_ang_vel_error_radps), each with one
// <path class="series" data-policy="..."> per policy through its points in
// load order and one <circle class="point" data-load-kg data-value> per
// row. Throws heft::Error if `rows` is empty or a value is not finite.
std::string PayloadSweepSvg(const std::vector<SweepRow>& rows, const std::string& title);

}  // namespace heft
