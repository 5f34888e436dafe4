// Small helpers for hand-written SVG figures (no plotting library): XML
// escaping, compact numbers, axis tick steps, and the grid, axis-title and
// legend markup the figures share. Used by the WPC cap trace
// (heft/wpc/trace_plot) and the evaluation plots (heft/eval/report).
#pragma once

#include <string>

namespace heft::svg {

// `s` with & < > " ' escaped for XML text and attribute values.
std::string EscapeXml(const std::string& s);

// `v` with at most two decimals and no trailing zeros ("1.5", "0", "12").
std::string Num(double v);

// The smallest of 1, 2, 5 x 10^k that splits `range` (> 0) into at most
// `max_ticks` steps.
double TickStep(double range, int max_ticks);

// A light horizontal grid line from x0 to x1 at y, `value` labelled just
// left of x0. One line of markup.
std::string HorizontalGridLine(double x0, double x1, double y, double value);
// A light vertical grid line at x from y0 down to y1 (the plot's bottom),
// `value` labelled under it.
std::string VerticalGridLine(double x, double y0, double y1, double value);
// An axis title (escaped): centred at (x, y) under the plot, or rotated
// along the left edge, centred at (x, y).
std::string XAxisTitle(double x, double y, const std::string& title);
std::string YAxisTitle(double x, double y, const std::string& title);
// A legend entry: a line from x0 to x1 at y in `stroke`, with `attributes`
// (e.g. stroke-width="2.5") added to it, and `label` (escaped) at label_x.
std::string LegendEntry(double x0, double x1, double y, const std::string& stroke, const std::string& attributes,
                        double label_x, const std::string& label);

}  // namespace heft::svg
