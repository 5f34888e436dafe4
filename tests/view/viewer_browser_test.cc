// `heft view` in headless Debian chromium: the page loads a generated clip,
// plays it, and its screenshot shows the robot. Everything stays on
// 127.0.0.1; chromium runs with the background-networking flags off
// (/work/.library/env notes) and a fresh profile. Skips when
// /usr/bin/chromium is missing (scripts/setup installs it).
#include <sys/wait.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <regex>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>
#include <zlib.h>

#include "heft/cluster/process.h"
#include "heft/motion/builtin_clips.h"
#include "heft/motion/npz.h"
#include "tests/sim/sim_test_util.h"

namespace heft {
namespace {

using testing::TempDir;

constexpr const char* kChromium = "/usr/bin/chromium";

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// An 8-bit RGB or RGBA PNG decoded to RGB.
struct Image {
  int width = 0, height = 0;
  std::vector<uint8_t> rgb;
  const uint8_t* at(int x, int y) const { return &rgb[3 * (static_cast<size_t>(y) * width + x)]; }
};

uint32_t Be32(const std::string& s, size_t at) {
  return (uint32_t(uint8_t(s[at])) << 24) | (uint32_t(uint8_t(s[at + 1])) << 16) |
         (uint32_t(uint8_t(s[at + 2])) << 8) | uint32_t(uint8_t(s[at + 3]));
}

// A tiny PNG reader (non-interlaced, 8-bit RGB/RGBA; what chromium writes).
// Returns an empty image on anything else.
Image DecodePng(const std::string& png) {
  Image img;
  if (png.size() < 33 || png.compare(0, 8, "\x89PNG\r\n\x1a\n") != 0) return img;
  std::string idat;
  int color_type = -1;
  for (size_t at = 8; at + 12 <= png.size();) {
    const uint32_t len = Be32(png, at);
    const std::string type = png.substr(at + 4, 4);
    if (at + 12 + len > png.size()) return {};
    if (type == "IHDR") {
      img.width = static_cast<int>(Be32(png, at + 8));
      img.height = static_cast<int>(Be32(png, at + 12));
      if (png[at + 16] != 8 || png[at + 18] != 0 || png[at + 19] != 0 || png[at + 20] != 0) return {};
      color_type = png[at + 17];
    } else if (type == "IDAT") {
      idat += png.substr(at + 8, len);
    }
    at += 12 + len;
  }
  const int bpp = color_type == 6 ? 4 : color_type == 2 ? 3 : 0;
  if (bpp == 0 || img.width <= 0) return {};
  const size_t stride = static_cast<size_t>(img.width) * bpp;
  std::vector<uint8_t> raw((stride + 1) * img.height);
  uLongf raw_len = raw.size();
  if (uncompress(raw.data(), &raw_len, reinterpret_cast<const Bytef*>(idat.data()), idat.size()) != Z_OK ||
      raw_len != raw.size()) {
    return {};
  }
  // Undo the per-row filters (None, Sub, Up, Average, Paeth).
  std::vector<uint8_t> cur(stride), prev(stride, 0);
  img.rgb.resize(static_cast<size_t>(img.width) * img.height * 3);
  for (int y = 0; y < img.height; ++y) {
    const uint8_t filter = raw[y * (stride + 1)];
    const uint8_t* in = &raw[y * (stride + 1) + 1];
    for (size_t i = 0; i < stride; ++i) {
      const int a = i >= static_cast<size_t>(bpp) ? cur[i - bpp] : 0, b = prev[i],
                c = i >= static_cast<size_t>(bpp) ? prev[i - bpp] : 0;
      int pred = 0;
      if (filter == 1) pred = a;
      if (filter == 2) pred = b;
      if (filter == 3) pred = (a + b) / 2;
      if (filter == 4) {
        const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
        pred = pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      cur[i] = static_cast<uint8_t>(in[i] + pred);
    }
    for (int x = 0; x < img.width; ++x) {
      for (int k = 0; k < 3; ++k) img.rgb[3 * (static_cast<size_t>(y) * img.width + x) + k] = cur[x * bpp + k];
    }
    std::swap(cur, prev);
  }
  return img;
}

// Runs chromium headless on `url` with the given output flag; returns its
// stdout. The flags keep it off the network (only 127.0.0.1 is asked for).
std::string RunChromium(const std::string& profile, const std::string& output_flag, const std::string& url) {
  const std::string cmd = std::string("timeout 120 ") + kChromium +
                          " --headless --no-sandbox --disable-gpu --disable-quic --no-first-run"
                          " --disable-background-networking --disable-component-update --disable-sync"
                          " --user-data-dir=" + profile + " " + output_flag +
                          " --window-size=800,600 --virtual-time-budget=5000 '" + url + "' 2>" + profile + ".log";
  std::string out;
  FILE* p = ::popen(cmd.c_str(), "r");
  if (p == nullptr) return out;
  char buf[4096];
  size_t n;
  while ((n = std::fread(buf, 1, sizeof(buf), p)) > 0) out.append(buf, n);
  ::pclose(p);
  return out;
}

TEST(HeftViewInChromium, PlaysAGeneratedClipAndTheScreenshotShowsTheRobot) {
  if (::access(kChromium, X_OK) != 0) {
    GTEST_SKIP() << kChromium << " is missing: install Debian's chromium (scripts/setup) to run the viewer test";
  }
  auto robot = testing::LoadRobot("g1");
  TempDir dir;
  const std::string npz = dir.File("squat_sway.npz");
  WriteNpz(npz, MakeSquatSwayClip(*robot, 4.0), robot->spec().root_body());

  // Port 0: heft view binds a free 127.0.0.1 port and prints it.
  const std::string log = dir.File("view.log");
  auto view = cluster::ChildProcess::Spawn(
      {cluster::ServiceBinary("heft"), "view", npz, "--robot", "g1", "--port", "0", "--no-open"}, log);
  std::smatch m;
  std::string text;
  const std::regex serving(R"(serving http://127\.0\.0\.1:(\d+)/)");
  for (int i = 0; i < 300 && !std::regex_search(text, m, serving); ++i) {
    ASSERT_TRUE(view.running()) << "heft view exited: " << view.Describe() << "\n" << ReadAll(log);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    text = ReadAll(log);
  }
  ASSERT_TRUE(std::regex_search(text, m, serving)) << text;
  // loop=0: playback stops on the last frame instead of wrapping to frame 0.
  // Chromium's virtual-time budget (5 s) is longer than the 4 s clip, so a
  // looping page can be dumped just after it wrapped (seen on a loaded
  // 2-core machine: frame=0, "playback did not advance").
  const std::string url = "http://127.0.0.1:" + m[1].str() + "/?play=1&loop=0";

  // The page reports in its title how many frames it drew and where it is.
  const std::string dom = RunChromium(dir.File("profile_dom"), "--dump-dom", url);
  std::smatch t;
  ASSERT_TRUE(std::regex_search(dom, t, std::regex(R"(heft-view ok frames_drawn=(\d+) frame=(\d+)/(\d+))")))
      << "no status title in the page:\n"
      << dom.substr(0, 2000) << "\nheft view log:\n"
      << ReadAll(log);
  EXPECT_GE(std::stoi(t[1].str()), 10) << "frames drawn";
  EXPECT_GT(std::stoi(t[2].str()), 0) << "playback did not advance";
  EXPECT_EQ(std::stoi(t[3].str()), 200) << "last frame (4 s at 50 Hz)";

  const std::string png = dir.File("shot.png");
  RunChromium(dir.File("profile_shot"), "--screenshot=" + png, url);
  const Image img = DecodePng(ReadAll(png));
  ASSERT_EQ(img.width, 800) << "screenshot " << png << " missing or not an 8-bit RGB(A) PNG; chromium said:\n"
                            << ReadAll(dir.File("profile_shot.log"));
  ASSERT_EQ(img.height, 600);
  // The reference robot is drawn in blue (#4a90d9, lit); the background,
  // grid and text are grey. Count clearly blue pixels in the 3D view, below
  // the legend and above the control bar.
  int blue = 0, background = 0;
  for (int y = 40; y < 550; ++y) {
    for (int x = 0; x < img.width; ++x) {
      const uint8_t* p = img.at(x, y);
      if (p[2] > 90 && p[2] > p[0] + 50 && p[2] > p[1] + 15) ++blue;
      if (std::abs(p[0] - 0x1e) < 6 && std::abs(p[1] - 0x22) < 6 && std::abs(p[2] - 0x26) < 6) ++background;
    }
  }
  EXPECT_GT(blue, 1500) << "robot pixels in " << png;
  EXPECT_GT(background, 100000) << "the page background should fill most of the view";
  view.Stop(5.0);
  EXPECT_EQ(view.exit_code(), 0) << view.Describe() << "\n" << ReadAll(log);
}

}  // namespace
}  // namespace heft
