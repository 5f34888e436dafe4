#include "heft/eval/report.h"

#include "heft/eval/csv.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <map>
#include <sstream>

#include <fmt/format.h>

#include "heft/common/error.h"
#include "heft/common/svg.h"

namespace heft {
namespace {

// An eval.csv written before the joint-acceleration columns (still read:
// those two metrics are then -1, not measured).
constexpr const char* kCsvHeaderWithoutJointAcc =
    "policy,robot,split,load_kg,rollouts,successes,success,final_xy_error_m,mpjpe_m,root_lin_vel_error_mps,"
    "root_ang_vel_error_radps,frames,mpjpe_local_m";
// Today's: the same columns, then the robot's and the reference's joint
// acceleration.
const std::string& CsvHeader() {
  static const std::string header = std::string(kCsvHeaderWithoutJointAcc) + ",joint_acc_radps2,ref_joint_acc_radps2";
  return header;
}

// A joint acceleration for a table: "—" where not measured.
std::string JointAcc(double v) { return v < 0 ? std::string("—") : fmt::format("{:.1f}", v); }

void CheckLabel(const std::string& s, const char* what) {
  if (s.find_first_of(",\"\n\r") != std::string::npos) {
    ThrowError("eval csv: {} '{}': expected no comma, quote or newline", what, s);
  }
}

// Policies in first-seen order.
std::vector<std::string> Policies(const std::vector<SweepRow>& rows) {
  std::vector<std::string> out;
  for (const auto& r : rows) {
    if (std::find(out.begin(), out.end(), r.policy) == out.end()) out.push_back(r.policy);
  }
  return out;
}

struct MetricColumn {
  const char* key;
  const char* title;  // table header
  const char* axis;   // plot axis
  bool higher_better;
  int decimals;
  double (*get)(const EvalMetrics&);
};

const std::vector<MetricColumn>& PaperColumns() {
  static const std::vector<MetricColumn> columns = {
      {"success", "Success ↑", "success", true, 2, [](const EvalMetrics& m) { return m.success; }},
      {"mpjpe_m", "MPJPE (m) ↓", "MPJPE (m)", false, 3, [](const EvalMetrics& m) { return m.mpjpe_m; }},
      {"root_lin_vel_error_mps", "Root Vel Error (m/s) ↓", "root vel error (m/s)", false, 3,
       [](const EvalMetrics& m) { return m.root_lin_vel_error_mps; }},
      {"root_ang_vel_error_radps", "Root Angvel Error (rad/s) ↓", "root angvel error (rad/s)", false, 3,
       [](const EvalMetrics& m) { return m.root_ang_vel_error_radps; }},
  };
  return columns;
}

}  // namespace

std::string SweepCsv(const std::vector<SweepRow>& rows) {
  std::string out = CsvHeader() + "\n";
  for (const auto& r : rows) {
    CheckLabel(r.policy, "policy");
    CheckLabel(r.robot, "robot");
    CheckLabel(r.split, "split");
    const EvalMetrics& m = r.metrics;
    out += fmt::format("{},{},{},{},{},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{},{:.6f},{:.6f},{:.6f}\n", r.policy,
                       r.robot, r.split, r.load_kg, m.rollouts, m.successes, m.success, m.final_xy_error_m,
                       m.mpjpe_m, m.root_lin_vel_error_mps, m.root_ang_vel_error_radps, m.frames, m.mpjpe_local_m,
                       m.joint_acc_radps2, m.ref_joint_acc_radps2);
  }
  return out;
}

std::vector<SweepRow> ParseSweepCsv(const std::string& text, const std::string& source) {
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line) || (line != CsvHeader() && line != kCsvHeaderWithoutJointAcc)) {
    ThrowError("{}: line 1: expected the eval.csv header '{}' (or, from before the joint-acceleration columns, "
               "'{}')", source, CsvHeader(), kCsvHeaderWithoutJointAcc);
  }
  const size_t fields = line == CsvHeader() ? 15 : 13;
  std::vector<SweepRow> rows;
  int number = 1;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    const auto f = eval_csv::SplitFields(line);
    if (f.size() != fields) ThrowError("{}: line {}: {} fields: expected {}", source, number, f.size(), fields);
    auto num = [&](int i) { return eval_csv::Number(f, i, source, number); };
    SweepRow r{f[0], f[1], f[2], num(3), {}};
    r.metrics.rollouts = static_cast<int>(num(4));
    r.metrics.successes = static_cast<int>(num(5));
    r.metrics.success = num(6);
    r.metrics.final_xy_error_m = num(7);
    r.metrics.mpjpe_m = num(8);
    r.metrics.root_lin_vel_error_mps = num(9);
    r.metrics.root_ang_vel_error_radps = num(10);
    r.metrics.frames = static_cast<long long>(num(11));
    r.metrics.mpjpe_local_m = num(12);
    if (fields == 15) {
      const struct {
        int index;
        const char* column;
        double* value;
      } accelerations[] = {{13, "joint_acc_radps2", &r.metrics.joint_acc_radps2},
                           {14, "ref_joint_acc_radps2", &r.metrics.ref_joint_acc_radps2}};
      for (const auto& a : accelerations) {
        const double v = num(a.index);
        if (v < 0 && v != -1) {
          ThrowError("{}: line {}: field {} ({}) '{}': expected a joint acceleration >= 0, or -1 (not measured)",
                     source, number, a.index + 1, a.column, f[a.index]);
        }
        *a.value = v;
      }
    }
    rows.push_back(r);
  }
  return rows;
}

std::string RolloutsCsv(const std::vector<RolloutTrace>& rollouts) {
  std::string out =
      "motion,segment,repeat,load_kg,horizon,frames,completed,final_xy_error_m,mpjpe_m,root_lin_vel_error_mps,"
      "root_ang_vel_error_radps,joint_acc_radps2,ref_joint_acc_radps2\n";
  for (const auto& r : rollouts) {
    const RolloutSums s = SumRollout(r);
    const double frames = std::max(1, s.frames);
    const double terms = std::max(1, s.frames * r.num_keypoints);
    out += fmt::format("{},{},{},{},{},{},{},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f},{:.6f}\n", r.motion, r.segment,
                       r.repeat, r.load_kg, r.horizon, s.frames, r.completed ? 1 : 0, s.final_xy_error,
                       s.keypoint_error_sum / terms, s.lin_vel_error_sum / frames, s.ang_vel_error_sum / frames,
                       MeanJointAcc(s.joint_acc_sum, s.joint_acc_terms),
                       MeanJointAcc(s.ref_joint_acc_sum, s.ref_joint_acc_terms));
  }
  return out;
}

namespace {

// One paper-layout table of rows of one split at one load.
std::string PaperTableOfSplit(const std::vector<const SweepRow*>& at, const std::string& split, double load_kg) {
  const auto& cols = PaperColumns();
  std::string out = fmt::format("**{} kg evaluation on {}**\n\n| Policy |", svg::Num(load_kg), split);
  for (const auto& c : cols) out += fmt::format(" {} |", c.title);
  out += "\n|:---|";
  for (size_t i = 0; i < cols.size(); ++i) out += "---:|";
  out += "\n";
  for (const SweepRow* r : at) {
    out += fmt::format("| {} |", r->policy);
    for (const auto& c : cols) {
      const std::string v = fmt::format("{:.{}f}", c.get(r->metrics), c.decimals);
      // Bold the best (as printed) of each column when comparing.
      bool best = at.size() > 1;
      for (const SweepRow* o : at) {
        const std::string ov = fmt::format("{:.{}f}", c.get(o->metrics), c.decimals);
        const double a = std::stod(v), b = std::stod(ov);
        if (c.higher_better ? b > a : b < a) best = false;
      }
      out += best ? fmt::format(" **{}** |", v) : fmt::format(" {} |", v);
    }
    out += "\n";
  }
  return out;
}

}  // namespace

std::string PaperTableMarkdown(const std::vector<SweepRow>& rows, double load_kg) {
  // One table per split (in first-seen order): the best of a column is only
  // meaningful among runs on the same motions.
  std::vector<std::string> splits;
  for (const auto& r : rows) {
    if (std::abs(r.load_kg - load_kg) < 1e-9 && std::find(splits.begin(), splits.end(), r.split) == splits.end()) {
      splits.push_back(r.split);
    }
  }
  if (splits.empty()) return PaperTableOfSplit({}, "", load_kg);
  std::string out;
  for (const std::string& split : splits) {
    std::vector<const SweepRow*> at;
    for (const auto& r : rows) {
      if (std::abs(r.load_kg - load_kg) < 1e-9 && r.split == split) at.push_back(&r);
    }
    if (!out.empty()) out += "\n";
    out += PaperTableOfSplit(at, split, load_kg);
  }
  return out;
}

std::string AllMetricsMarkdown(const std::vector<SweepRow>& rows) {
  std::string out =
      "| Policy | Split | Load (kg) | Rollouts | Success | e_XY (m) | MPJPE (m) | MPJPE root-relative (m) | "
      "Root Vel Error (m/s) | Root Angvel Error (rad/s) | Joint acc (rad/s²) | Reference joint acc (rad/s²) | "
      "Frames |\n"
      "|:---|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n";
  for (const std::string& p : Policies(rows)) {
    for (const auto& r : rows) {
      if (r.policy != p) continue;
      const EvalMetrics& m = r.metrics;
      out += fmt::format(
          "| {} | {} | {} | {} | {:.2f} ({}/{}) | {:.3f} | {:.3f} | {:.3f} | {:.3f} | {:.3f} | {} | {} | {} |\n",
          r.policy, r.split, svg::Num(r.load_kg), m.rollouts, m.success, m.successes, m.rollouts, m.final_xy_error_m,
          m.mpjpe_m, m.mpjpe_local_m, m.root_lin_vel_error_mps, m.root_ang_vel_error_radps,
          JointAcc(m.joint_acc_radps2), JointAcc(m.ref_joint_acc_radps2), m.frames);
    }
  }
  return out;
}

std::string ReportMarkdown(const std::vector<SweepRow>& rows) {
  // 0 kg when every policy has it, else the smallest load they share.
  const auto policies = Policies(rows);
  std::vector<double> shared;
  for (const auto& r : rows) {
    bool everywhere = true;
    for (const auto& p : policies) {
      everywhere &= std::any_of(rows.begin(), rows.end(), [&](const SweepRow& o) {
        return o.policy == p && std::abs(o.load_kg - r.load_kg) < 1e-9;
      });
    }
    if (everywhere) shared.push_back(r.load_kg);
  }
  std::string out = "# Evaluation\n\n";
  if (!shared.empty()) {
    out += PaperTableMarkdown(rows, *std::min_element(shared.begin(), shared.end())) + "\n";
  }
  out += "## All metrics\n\nSuccess is segment-weighted; e_XY is the mean over rollouts; MPJPE and the root "
         "velocity errors are frame-weighted over completed and evaluated frames; joint acc is the mean |q''| of the "
         "joints (a policy that chatters shows here), beside the clean reference's (heft/eval/metrics.h).\n\n";
  out += AllMetricsMarkdown(rows);
  return out;
}

std::string PayloadSweepSvg(const std::vector<SweepRow>& rows, const std::string& title) {
  if (rows.empty()) ThrowError("payload plot '{}': no rows", title);
  // Panel geometry (px): 2 x 2 panels under a title and a legend.
  constexpr double kPanelW = 420, kPanelH = 280, kLeft = 64, kRight = 20, kTop = 30, kBottom = 44;
  constexpr double kHeader = 64;
  const double width = 2 * kPanelW, height = kHeader + 2 * kPanelH;
  static const char* kColors[] = {"#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
                                  "#7f7f7f"};
  const auto policies = Policies(rows);
  double x_min = rows.front().load_kg, x_max = rows.front().load_kg;
  for (const auto& r : rows) {
    x_min = std::min(x_min, r.load_kg);
    x_max = std::max(x_max, r.load_kg);
  }
  if (x_max - x_min < 1e-9) {
    x_min = std::max(0.0, x_min - 5);
    x_max = x_min + 10;
  }
  std::string out = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{0}\" height=\"{1}\" viewBox=\"0 0 {0} {1}\" "
      "font-family=\"sans-serif\" font-size=\"12\">\n<title>{2}</title>\n<rect width=\"{0}\" height=\"{1}\" "
      "fill=\"white\"/>\n<text x=\"{3}\" y=\"22\" text-anchor=\"middle\" font-size=\"15\">{2}</text>\n",
      svg::Num(width), svg::Num(height), svg::EscapeXml(title), svg::Num(width / 2));
  // Legend: one swatch per policy.
  for (size_t p = 0; p < policies.size(); ++p) {
    const double lx = 64 + 170.0 * static_cast<double>(p % 4), ly = 42 + 16.0 * static_cast<double>(p / 4);
    out += svg::LegendEntry(lx, lx + 20, ly, kColors[p % 8], "stroke-width=\"2.5\"", lx + 26, policies[p]);
  }
  const auto& cols = PaperColumns();
  for (size_t c = 0; c < cols.size(); ++c) {
    const MetricColumn& col = cols[c];
    const double ox = kPanelW * static_cast<double>(c % 2), oy = kHeader + kPanelH * static_cast<double>(c / 2);
    double top = col.higher_better ? 1.0 : 0.0;
    for (const auto& r : rows) {
      const double v = col.get(r.metrics);
      if (!std::isfinite(v)) ThrowError("payload plot '{}': {} of '{}' at {} kg is not finite", title, col.key, r.policy, r.load_kg);
      top = std::max(top, v);
    }
    if (!(top > 0)) top = 1.0;
    const double y_tick = svg::TickStep(top * 1.1, 5);
    const double y_max = col.higher_better && top <= 1.0 ? 1.0 : std::ceil(top * 1.1 / y_tick) * y_tick;
    const double pw = kPanelW - kLeft - kRight, ph = kPanelH - kTop - kBottom;
    auto x_px = [&](double kg) { return ox + kLeft + pw * (kg - x_min) / (x_max - x_min); };
    auto y_px = [&](double v) { return oy + kTop + ph * (1.0 - v / y_max); };
    out += fmt::format("<g class=\"panel\" data-metric=\"{}\">\n<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" "
                       "fill=\"none\" stroke=\"#444\"/>\n",
                       col.key, svg::Num(ox + kLeft), svg::Num(oy + kTop), svg::Num(pw), svg::Num(ph));
    for (double v = 0; v <= y_max + 1e-9; v += svg::TickStep(y_max, 5)) {
      out += svg::HorizontalGridLine(ox + kLeft, ox + kLeft + pw, y_px(v), v);
    }
    const double x_tick = svg::TickStep(x_max - x_min, 7);
    for (double kg = std::ceil(x_min / x_tick) * x_tick; kg <= x_max + 1e-9; kg += x_tick) {
      out += svg::VerticalGridLine(x_px(kg), oy + kTop, oy + kTop + ph, kg);
    }
    out += svg::XAxisTitle(ox + kLeft + pw / 2, oy + kPanelH - 8, "total load (kg)");
    out += svg::YAxisTitle(ox + 16, oy + kTop + ph / 2, col.axis);
    for (size_t p = 0; p < policies.size(); ++p) {
      std::vector<const SweepRow*> series;
      for (const auto& r : rows) {
        if (r.policy == policies[p]) series.push_back(&r);
      }
      std::sort(series.begin(), series.end(),
                [](const SweepRow* a, const SweepRow* b) { return a->load_kg < b->load_kg; });
      std::string d;
      for (const SweepRow* r : series) {
        d += fmt::format("{}{} {}", d.empty() ? "M" : " L", svg::Num(x_px(r->load_kg)),
                         svg::Num(y_px(col.get(r->metrics))));
      }
      out += fmt::format("<path class=\"series\" data-policy=\"{}\" d=\"{}\" fill=\"none\" stroke=\"{}\" "
                         "stroke-width=\"2\"/>\n",
                         svg::EscapeXml(policies[p]), d, kColors[p % 8]);
      for (const SweepRow* r : series) {
        out += fmt::format("<circle class=\"point\" data-policy=\"{}\" data-load-kg=\"{}\" data-value=\"{}\" "
                           "cx=\"{}\" cy=\"{}\" r=\"3\" fill=\"{}\"/>\n",
                           svg::EscapeXml(policies[p]), r->load_kg, col.get(r->metrics), svg::Num(x_px(r->load_kg)),
                           svg::Num(y_px(col.get(r->metrics))), kColors[p % 8]);
      }
    }
    out += "</g>\n";
  }
  out += "</svg>\n";
  return out;
}

}  // namespace heft
