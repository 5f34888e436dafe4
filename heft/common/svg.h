// Small helpers for hand-written SVG figures (no plotting library): XML
// escaping, compact numbers and axis tick steps. Used by the WPC cap trace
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

}  // namespace heft::svg
