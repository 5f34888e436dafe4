#include "heft/common/svg.h"

#include <cmath>

#include <fmt/format.h>

namespace heft::svg {

std::string EscapeXml(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string Num(double v) {
  std::string s = fmt::format("{:.2f}", v);
  while (s.back() == '0') s.pop_back();
  if (s.back() == '.') s.pop_back();
  return s == "-0" ? "0" : s;
}

double TickStep(double range, int max_ticks) {
  const double raw = range / max_ticks;
  const double base = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    if (m * base >= raw) return m * base;
  }
  return 10 * base;
}

std::string HorizontalGridLine(double x0, double x1, double y, double value) {
  return fmt::format("<line x1=\"{0}\" x2=\"{1}\" y1=\"{2}\" y2=\"{2}\" stroke=\"#ddd\"/>"
                     "<text x=\"{3}\" y=\"{4}\" text-anchor=\"end\">{5}</text>\n",
                     Num(x0), Num(x1), Num(y), Num(x0 - 6), Num(y + 4), Num(value));
}

std::string VerticalGridLine(double x, double y0, double y1, double value) {
  return fmt::format("<line x1=\"{0}\" x2=\"{0}\" y1=\"{1}\" y2=\"{2}\" stroke=\"#ddd\"/>"
                     "<text x=\"{0}\" y=\"{3}\" text-anchor=\"middle\">{4}</text>\n",
                     Num(x), Num(y0), Num(y1), Num(y1 + 16), Num(value));
}

std::string XAxisTitle(double x, double y, const std::string& title) {
  return fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">{}</text>\n", Num(x), Num(y), EscapeXml(title));
}

std::string YAxisTitle(double x, double y, const std::string& title) {
  return fmt::format("<text transform=\"translate({} {}) rotate(-90)\" text-anchor=\"middle\">{}</text>\n", Num(x),
                     Num(y), EscapeXml(title));
}

std::string LegendEntry(double x0, double x1, double y, const std::string& stroke, const std::string& attributes,
                        double label_x, const std::string& label) {
  return fmt::format("<line x1=\"{0}\" x2=\"{1}\" y1=\"{2}\" y2=\"{2}\" stroke=\"{3}\" {4}/>"
                     "<text x=\"{5}\" y=\"{6}\">{7}</text>\n",
                     Num(x0), Num(x1), Num(y), stroke, attributes, Num(label_x), Num(y + 4), EscapeXml(label));
}

}  // namespace heft::svg
