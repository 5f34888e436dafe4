#include "heft/wpc/trace_plot.h"

#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "heft/common/error.h"
#include "heft/rl/checkpoint.h"
#include "tests/wpc/wpc_test_util.h"

namespace heft {
namespace {

using testing::ErrorOf;

int Count(const std::string& s, const std::string& what) {
  int n = 0;
  for (size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + 1)) ++n;
  return n;
}

// Tags nest and close (no DTD, comments or CDATA: the writer emits none).
bool WellFormed(const std::string& svg, std::string* why) {
  std::vector<std::string> open;
  for (size_t i = svg.find('<'); i != std::string::npos; i = svg.find('<', i + 1)) {
    const size_t end = svg.find('>', i);
    if (end == std::string::npos) return *why = "unclosed tag", false;
    const std::string tag = svg.substr(i + 1, end - i - 1);
    if (tag.find('<') != std::string::npos) return *why = "'<' inside a tag", false;
    if (tag.empty()) return *why = "empty tag", false;
    if (tag[0] == '/') {
      if (open.empty() || open.back() != tag.substr(1)) return *why = "mismatched </" + tag.substr(1) + ">", false;
      open.pop_back();
    } else if (tag.back() != '/') {
      open.push_back(tag.substr(0, tag.find_first_of(" \n")));
    }
    // Text between tags has no raw '&' other than entities.
    const size_t next = svg.find('<', end);
    const std::string text = svg.substr(end + 1, next == std::string::npos ? std::string::npos : next - end - 1);
    for (size_t a = text.find('&'); a != std::string::npos; a = text.find('&', a + 1)) {
      if (text.find(';', a) == std::string::npos) return *why = "raw '&' in text", false;
    }
  }
  if (!open.empty()) return *why = "<" + open.back() + "> never closed", false;
  return true;
}

std::string Attribute(const std::string& svg, const std::string& element_marker, const std::string& name) {
  const size_t at = svg.find(element_marker);
  if (at == std::string::npos) return "";
  const size_t begin = svg.find(name + "=\"", at);
  if (begin == std::string::npos) return "";
  const size_t value = begin + name.size() + 2;
  return svg.substr(value, svg.find('"', value) - value);
}

double AttributeNumber(const std::string& svg, const std::string& element_marker, const std::string& name) {
  return std::strtod(Attribute(svg, element_marker, name).c_str(), nullptr);
}

// A path's commands as (letter, number) pairs; M takes two numbers.
struct Command {
  char op;
  double a, b;
};
std::vector<Command> ParsePath(const std::string& d) {
  std::vector<Command> out;
  const char* p = d.c_str();
  while (*p) {
    if (*p == ' ') {
      ++p;
      continue;
    }
    Command c{*p++, 0, 0};
    char* end = nullptr;
    c.a = std::strtod(p, &end);
    p = end;
    if (c.op == 'M') {
      c.b = std::strtod(p, &end);
      p = end;
    }
    out.push_back(c);
  }
  return out;
}

struct Axes {
  double left, top, width, height, x_max, y_max;
  explicit Axes(const std::string& svg)
      : left(AttributeNumber(svg, "class=\"plot-area\"", "x")),
        top(AttributeNumber(svg, "class=\"plot-area\"", "y")),
        width(AttributeNumber(svg, "class=\"plot-area\"", "width")),
        height(AttributeNumber(svg, "class=\"plot-area\"", "height")),
        x_max(AttributeNumber(svg, "<svg", "data-x-max")),
        y_max(AttributeNumber(svg, "<svg", "data-y-max")) {}
  double Time(double x) const { return (x - left) / width * x_max; }
  double Kg(double y) const { return (1.0 - (y - top) / height) * y_max; }
  bool Inside(double x, double y) const {
    return x >= left - 1e-6 && x <= left + width + 1e-6 && y >= top - 1e-6 && y <= top + height + 1e-6;
  }
};

TEST(CapTraceSvg, IsWellFormedWithOnePathPerSeries) {
  const std::vector<LoadSample> samples = {{0.5, 10}, {6.0, 0}, {11.0, 12.5}, {14.9, 3}};
  const std::string svg = CapTraceSvg("walk <fast> & \"slow\"", {30, 0, 12.5}, 5.0, samples);
  EXPECT_EQ(svg.rfind("<svg ", 0), 0u);
  EXPECT_EQ(svg.substr(svg.size() - 7), "</svg>\n");
  std::string why;
  EXPECT_TRUE(WellFormed(svg, &why)) << why;
  EXPECT_EQ(Count(svg, "<path"), 2);
  EXPECT_EQ(Count(svg, "class=\"cap\""), 1);
  EXPECT_EQ(Count(svg, "class=\"load\""), 1);
  EXPECT_NE(svg.find("walk &lt;fast&gt; &amp; &quot;slow&quot;"), std::string::npos);
  EXPECT_EQ(svg.find("<fast>"), std::string::npos);
}

TEST(CapTraceSvg, CapStepsAndLoadDotsMapBackToTheirValues) {
  const std::vector<double> caps = {30, 0, 12.5};
  const std::vector<LoadSample> samples = {{0.5, 10}, {6.0, 0}, {11.0, 12.5}, {14.9, 3}};
  const std::string svg = CapTraceSvg("walk", caps, 5.0, samples);
  const Axes axes(svg);
  EXPECT_EQ(axes.x_max, 15.0);
  EXPECT_GE(axes.y_max, 30.0);
  // Cap: M x0 y0 H x1, then V y H x per window.
  const auto cap = ParsePath(Attribute(svg, "class=\"cap\"", "d"));
  ASSERT_EQ(cap.size(), 2 * caps.size());
  double y = 0;
  for (size_t k = 0; k < caps.size(); ++k) {
    const Command& level = cap[2 * k];
    const Command& run = cap[2 * k + 1];
    if (k == 0) {
      ASSERT_EQ(level.op, 'M');
      EXPECT_NEAR(axes.Time(level.a), 0.0, 1e-3);
      y = level.b;
    } else {
      ASSERT_EQ(level.op, 'V');
      y = level.a;
    }
    ASSERT_EQ(run.op, 'H');
    EXPECT_NEAR(axes.Kg(y), caps[k], 0.01) << "window " << k;
    EXPECT_NEAR(axes.Time(run.a), 5.0 * (k + 1), 0.01) << "window " << k;
    EXPECT_TRUE(axes.Inside(run.a, y));
  }
  // Loads: one "M x y h0.1" dot per sample.
  const auto dots = ParsePath(Attribute(svg, "class=\"load\"", "d"));
  ASSERT_EQ(dots.size(), 2 * samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    ASSERT_EQ(dots[2 * i].op, 'M');
    EXPECT_NEAR(axes.Time(dots[2 * i].a), samples[i].t_s, 0.01);
    EXPECT_NEAR(axes.Kg(dots[2 * i].b), samples[i].load_kg, 0.01);
    EXPECT_TRUE(axes.Inside(dots[2 * i].a, dots[2 * i].b));
  }
}

TEST(CapTraceSvg, RejectsBadWindowsAndValues) {
  EXPECT_EQ(ErrorOf([] { CapTraceSvg("m", {1}, 0.0, {}); }), "cap trace: window_s 0: expected > 0 s");
  EXPECT_EQ(ErrorOf([] { CapTraceSvg("m", {1, -2}, 5.0, {}); }),
            "cap trace 'm': cap [1] -2 kg: expected a finite value >= 0");
  EXPECT_NE(ErrorOf([] { CapTraceSvg("m", {1}, 5.0, {{1.0, std::nan("")}}); }).find("sample [0]"), std::string::npos);
  // An unlabeled motion still plots (an empty cap curve).
  EXPECT_EQ(Count(CapTraceSvg("m", {}, 5.0, {}), "<path"), 2);
}

TEST(SampleTrainingLoads, TrainingLoadsStayUnderTheWindowCapsAndPlot) {
  auto robot = testing::LoadRobot("g1");
  auto caps = std::make_shared<WindowCaps>(30.0);
  const std::vector<double> cap = {20.0, 0.0, 30.0};
  caps->SetMotionCaps("standing", cap);
  auto motions = testing::StandAndSway(*robot, 15.0);
  TraceSamplingOptions options;
  options.num_envs = 6;
  options.num_threads = 2;
  options.steps = 300;
  auto config = testing::TestExpertEnvConfig();
  const auto samples = SampleTrainingLoads(config, robot, (*motions)[0], caps, nullptr, options);
  ASSERT_EQ(samples.size(), static_cast<size_t>(6 * 301));
  double highest = 0;
  for (const LoadSample& s : samples) {
    const int w = static_cast<int>(std::floor(s.t_s / 5.0));
    ASSERT_GE(w, 0);
    ASSERT_LT(w, 3);
    ASSERT_LE(s.load_kg, cap[w]) << "t " << s.t_s;
    highest = std::max(highest, s.load_kg);
  }
  EXPECT_GT(highest, 0.0);
  // Same seed, same samples.
  const auto again = SampleTrainingLoads(config, robot, (*motions)[0], caps, nullptr, options);
  ASSERT_EQ(again.size(), samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    ASSERT_EQ(again[i].t_s, samples[i].t_s);
    ASSERT_EQ(again[i].load_kg, samples[i].load_kg);
  }

  testing::TempDir dir;
  WriteCapTraceSvg(dir.File("trace.svg"), "standing", cap, 5.0, samples);
  const std::string svg = ReadFileBytes(dir.File("trace.svg"));
  EXPECT_EQ(svg, CapTraceSvg("standing", cap, 5.0, samples));
  std::string why;
  EXPECT_TRUE(WellFormed(svg, &why)) << why;
  const Axes axes(svg);
  const auto dots = ParsePath(Attribute(svg, "class=\"load\"", "d"));
  ASSERT_EQ(dots.size(), 2 * samples.size());
  for (size_t i = 0; i < samples.size(); ++i) {
    ASSERT_TRUE(axes.Inside(dots[2 * i].a, dots[2 * i].b)) << "sample " << i;
    ASSERT_NEAR(axes.Kg(dots[2 * i].b), samples[i].load_kg, 0.01) << "sample " << i;
  }
}

}  // namespace
}  // namespace heft
