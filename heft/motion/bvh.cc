// BVH import: a cursor tokenizer that keeps line numbers, a recursive
// descent HIERARCHY parser, a line-oriented MOTION parser, then forward
// kinematics with unit/axis conversion and resampling.
#include "heft/motion/bvh.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <string_view>

#include "heft/common/error.h"
#include "heft/common/math.h"
#include "heft/common/text_proto.h"

namespace heft {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Assumed standing height when the unit scale is guessed (m).
constexpr double kGuessedStandingHeightM = 1.7;

bool IsBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }

// Parses a whole token as a finite double (a leading '+' is allowed).
bool ParseDouble(std::string_view token, double* out) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  if (token.empty()) return false;
  const char* end = token.data() + token.size();
  const auto result = std::from_chars(token.data(), end, *out);
  return result.ec == std::errc() && result.ptr == end && std::isfinite(*out);
}

bool ParseInt(std::string_view token, int* out) {
  if (token.empty()) return false;
  const char* end = token.data() + token.size();
  const auto result = std::from_chars(token.data(), end, *out);
  return result.ec == std::errc() && result.ptr == end;
}

// Walks the text token by token. Tokens are separated by whitespace; '{'
// and '}' are tokens of their own even when glued to a word.
class Cursor {
 public:
  Cursor(const std::string& text, const std::string& source) : text_(text), source_(source) {}

  // Next token, or an empty view at end of file; line() is its line.
  std::string_view Next() {
    while (pos_ < text_.size() && (IsBlank(text_[pos_]) || text_[pos_] == '\n')) {
      if (text_[pos_] == '\n') ++line_;
      ++pos_;
    }
    // At end of file, report the line of the last token.
    if (pos_ >= text_.size()) return {};
    token_line_ = line_;
    const size_t start = pos_;
    if (text_[pos_] == '{' || text_[pos_] == '}') {
      ++pos_;
    } else {
      while (pos_ < text_.size() && !IsBlank(text_[pos_]) && text_[pos_] != '\n' && text_[pos_] != '{' &&
             text_[pos_] != '}') {
        ++pos_;
      }
    }
    return std::string_view(text_).substr(start, pos_ - start);
  }

  // Next token, which must be `expected`; `what` says where it was expected.
  void Expect(std::string_view expected, const std::string& what) {
    const std::string_view t = Next();
    if (t.empty()) Fail("file ends early: expected '{}' {}", expected, what);
    if (t != expected) Fail("expected '{}' {}, found '{}'", expected, what, t);
  }

  double NextNumber(const std::string& what) {
    const std::string_view t = Next();
    if (t.empty()) Fail("file ends early: expected a number ({})", what);
    double v = 0;
    if (!ParseDouble(t, &v)) Fail("bad number '{}' ({})", t, what);
    return v;
  }

  // Throws "SOURCE:LINE: message" for the last token's line.
  template <typename... Args>
  [[noreturn]] void Fail(fmt::format_string<Args...> format, Args&&... args) const {
    FailAt(token_line_, format, std::forward<Args>(args)...);
  }
  template <typename... Args>
  [[noreturn]] void FailAt(int line, fmt::format_string<Args...> format, Args&&... args) const {
    ThrowError("{}:{}: {}", source_, line, fmt::format(format, std::forward<Args>(args)...));
  }

  int line() const { return token_line_; }
  const std::string& text() const { return text_; }
  size_t pos() const { return pos_; }
  int current_line() const { return line_; }

 private:
  const std::string& text_;
  const std::string& source_;
  size_t pos_ = 0;
  int line_ = 1;
  int token_line_ = 1;
};

bool ChannelFromName(std::string_view name, BvhChannel* out) {
  static constexpr std::pair<std::string_view, BvhChannel> kNames[] = {
      {"Xposition", BvhChannel::kXposition}, {"Yposition", BvhChannel::kYposition},
      {"Zposition", BvhChannel::kZposition}, {"Xrotation", BvhChannel::kXrotation},
      {"Yrotation", BvhChannel::kYrotation}, {"Zrotation", BvhChannel::kZrotation}};
  for (const auto& [n, c] : kNames) {
    if (name == n) {
      *out = c;
      return true;
    }
  }
  return false;
}

void ReadOffset(Cursor* cur, const std::string& joint, double* offset) {
  for (int i = 0; i < 3; ++i) offset[i] = cur->NextNumber("OFFSET of joint '" + joint + "'");
}

// Parses "NAME { ... }" after ROOT or JOINT; appends the joint, its
// children and End Sites to `bvh` in depth-first order.
void ParseJoint(Cursor* cur, int parent, BvhMotion* bvh) {
  const std::string_view name_token = cur->Next();
  if (name_token.empty()) cur->Fail("file ends early: expected a joint name");
  if (name_token == "{" || name_token == "}") cur->Fail("expected a joint name, found '{}'", name_token);
  const int index = static_cast<int>(bvh->joints.size());
  bvh->joints.emplace_back();
  bvh->joints[index].name = std::string(name_token);
  bvh->joints[index].parent = parent;
  const std::string name = bvh->joints[index].name;
  cur->Expect("{", "after joint name '" + name + "'");
  const int open_line = cur->line();
  bool has_offset = false;
  while (true) {
    const std::string_view t = cur->Next();
    if (t.empty()) {
      cur->Fail("file ends early: missing '}}' closing joint '{}' (opened at line {})", name, open_line);
    } else if (t == "}") {
      break;
    } else if (t == "OFFSET") {
      ReadOffset(cur, name, bvh->joints[index].offset);
      has_offset = true;
    } else if (t == "CHANNELS") {
      const std::string_view n_token = cur->Next();
      int n = 0;
      if (!ParseInt(n_token, &n) || n < 0) {
        cur->Fail("bad channel count '{}' in joint '{}' (expected a whole number >= 0)", n_token, name);
      }
      auto& joint = bvh->joints[index];
      joint.channels.clear();
      joint.first_channel = bvh->num_channels;
      for (int i = 0; i < n; ++i) {
        const std::string_view c = cur->Next();
        if (c.empty()) cur->Fail("file ends early: joint '{}' declares {} channels, found {}", name, n, i);
        BvhChannel channel;
        if (!ChannelFromName(c, &channel)) {
          cur->Fail("unknown channel name '{}' in joint '{}' (expected Xposition, Yposition, Zposition, "
                    "Xrotation, Yrotation or Zrotation)",
                    c, name);
        }
        joint.channels.push_back(channel);
      }
      bvh->num_channels += n;
    } else if (t == "JOINT") {
      ParseJoint(cur, index, bvh);
    } else if (t == "End") {
      cur->Expect("Site", "after 'End' in joint '" + name + "'");
      BvhJoint end;
      end.name = name + "_end";
      end.parent = index;
      end.end_site = true;
      end.first_channel = bvh->num_channels;
      cur->Expect("{", "after 'End Site' in joint '" + name + "'");
      const int end_line = cur->line();
      cur->Expect("OFFSET", "in the End Site of joint '" + name + "'");
      ReadOffset(cur, end.name, end.offset);
      const std::string_view close = cur->Next();
      if (close.empty()) {
        cur->Fail("file ends early: missing '}}' closing the End Site of joint '{}' (opened at line {})", name,
                  end_line);
      }
      if (close != "}") cur->Fail("expected '}}' closing the End Site of joint '{}', found '{}'", name, close);
      bvh->joints.push_back(end);
    } else {
      cur->Fail("unexpected '{}' in joint '{}' (opened at line {}): expected OFFSET, CHANNELS, JOINT, "
                "End Site or '}}'",
                t, name, open_line);
    }
  }
  if (!has_offset) cur->Fail("joint '{}' (line {}) has no OFFSET", name, open_line);
}

// Local transform of joint j in frame f: rotation R = R_ch1 * R_ch2 * ...
// in the listed channel order; translation = OFFSET + position channels,
// except a root's position channels, which give its position (they replace
// the OFFSET on their axes: LaFAN1's and MotionBuilder's files set the
// root OFFSET to the first frame's position, CMU's to zero).
void LocalTransform(const BvhMotion& bvh, int f, int j, Quat* q, Vec3* t) {
  const BvhJoint& joint = bvh.joints[j];
  *q = Quat::Identity();
  *t = Vec3(joint.offset[0], joint.offset[1], joint.offset[2]);
  const double* v = bvh.values.data() + static_cast<size_t>(f) * bvh.num_channels + joint.first_channel;
  const bool root = joint.parent < 0;
  auto position = [&](int axis, double value) { (*t)[axis] = root ? value : (*t)[axis] + value; };
  for (size_t c = 0; c < joint.channels.size(); ++c) {
    const double angle = v[c] * kPi / 180.0;
    switch (joint.channels[c]) {
      case BvhChannel::kXposition: position(0, v[c]); break;
      case BvhChannel::kYposition: position(1, v[c]); break;
      case BvhChannel::kZposition: position(2, v[c]); break;
      case BvhChannel::kXrotation: *q = *q * Quat(Eigen::AngleAxisd(angle, Vec3::UnitX())); break;
      case BvhChannel::kYrotation: *q = *q * Quat(Eigen::AngleAxisd(angle, Vec3::UnitY())); break;
      case BvhChannel::kZrotation: *q = *q * Quat(Eigen::AngleAxisd(angle, Vec3::UnitZ())); break;
    }
  }
}

// Source frame rate; 1 / frame time snapped to a whole number within 0.1%
// (".0083333" is 120 Hz, not 120.0005 Hz).
double SourceFps(double frame_time_s) {
  const double fps = 1.0 / frame_time_s;
  const double rounded = std::round(fps);
  return (rounded > 0 && std::abs(fps - rounded) < 1e-3 * rounded) ? rounded : fps;
}

}  // namespace

BvhMotion ParseBvh(const std::string& text, const std::string& source) {
  BvhMotion bvh;
  bvh.source = source;
  Cursor cur(text, source);
  cur.Expect("HIERARCHY", "at the start of a BVH file");
  std::string_view t = cur.Next();
  if (t != "ROOT") {
    if (t.empty()) cur.Fail("file ends early: expected 'ROOT'");
    cur.Fail("expected 'ROOT', found '{}'", t);
  }
  while (t == "ROOT") {
    ParseJoint(&cur, -1, &bvh);
    t = cur.Next();
  }
  if (t.empty()) cur.Fail("file ends early: expected 'MOTION' after the HIERARCHY");
  if (t != "MOTION") cur.Fail("expected 'ROOT' or 'MOTION', found '{}'", t);
  cur.Expect("Frames:", "after MOTION");
  const std::string_view frames_token = cur.Next();
  const int frames_line = cur.line();
  if (!ParseInt(frames_token, &bvh.num_frames) || bvh.num_frames < 0) {
    cur.Fail("bad frame count '{}' after 'Frames:' (expected a whole number >= 0)", frames_token);
  }
  cur.Expect("Frame", "after the frame count");
  cur.Expect("Time:", "after 'Frame'");
  bvh.frame_time_s = cur.NextNumber("Frame Time");
  if (bvh.frame_time_s <= 0) cur.Fail("bad Frame Time {} (expected > 0 seconds)", bvh.frame_time_s);

  // MOTION data: one frame per non-blank line, num_channels numbers each.
  bvh.values.reserve(static_cast<size_t>(bvh.num_frames) * bvh.num_channels);
  const std::string& s = cur.text();
  size_t pos = cur.pos();
  int line = cur.current_line();
  // The rest of the Frame Time line must be empty.
  while (pos < s.size() && s[pos] != '\n') {
    if (!IsBlank(s[pos])) cur.FailAt(line, "unexpected text after Frame Time");
    ++pos;
  }
  int frame = 0;
  int last_line = line;  // last line with a frame, for "ends early"
  while (pos < s.size()) {
    // Step over the newline ending the previous line.
    ++pos;
    ++line;
    size_t line_end = s.find('\n', pos);
    if (line_end == std::string::npos) line_end = s.size();
    int count = 0;
    size_t p = pos;
    while (true) {
      while (p < line_end && IsBlank(s[p])) ++p;
      if (p >= line_end) break;
      size_t q = p;
      while (q < line_end && !IsBlank(s[q])) ++q;
      const std::string_view token(s.data() + p, q - p);
      double v = 0;
      if (!ParseDouble(token, &v)) {
        cur.FailAt(line, "bad number '{}' (frame {}, value {})", token, frame, count + 1);
      }
      if (frame < bvh.num_frames && count < bvh.num_channels) bvh.values.push_back(v);
      ++count;
      p = q;
    }
    pos = line_end;
    if (count == 0) continue;
    last_line = line;
    if (frame >= bvh.num_frames) {
      cur.FailAt(line, "more frames than the {} declared by 'Frames:' at line {}", bvh.num_frames, frames_line);
    }
    if (count != bvh.num_channels) {
      cur.FailAt(line, "frame {} has {} values, expected {} (the channels declared in HIERARCHY)", frame, count,
                 bvh.num_channels);
    }
    ++frame;
  }
  if (frame < bvh.num_frames) {
    cur.FailAt(last_line, "file ends early: {} of the {} frames declared by 'Frames:' at line {}", frame,
               bvh.num_frames, frames_line);
  }
  return bvh;
}

BvhMotion LoadBvhFile(const std::string& path) { return ParseBvh(ReadFileOrThrow(path), path); }

HumanMotion BvhToHumanMotion(const BvhMotion& bvh, const BvhImportOptions& options) {
  const int num_joints = static_cast<int>(bvh.joints.size());
  const int n = bvh.num_frames;
  if (num_joints == 0) ThrowError("{}: BVH has no joints", bvh.source);
  if (n < 1) ThrowError("{}: BVH has no frames (Frames: {})", bvh.source, n);
  if (options.unit_scale_m < 0) {
    ThrowError("{}: unit_scale_m {} (expected > 0 metres per unit, or 0 to guess)", bvh.source,
               options.unit_scale_m);
  }

  // Axis change heft <- file. BVH is y-up; CMU's skeleton (and the usual
  // BVH rest pose) faces +z with its left side on +x: LeftHip has x > 0 and
  // the toe End Sites have z > 0 in 131_01.bvh. heft is x forward, y left,
  // z up, so heft = C * file with (x, y, z)_heft = (z, x, y)_file, a proper
  // rotation (cyclic permutation, det +1). Rotations map as C R C^T.
  Mat3 c = Mat3::Identity();
  if (options.y_up) c << 0, 0, 1, 1, 0, 0, 0, 1, 0;
  const Quat cq(c);
  const int up = options.y_up ? 1 : 2;

  // Local rotation and translation of every joint in every source frame.
  std::vector<Quat> local_q(static_cast<size_t>(n) * num_joints);
  std::vector<Vec3> local_t(static_cast<size_t>(n) * num_joints);
  for (int f = 0; f < n; ++f) {
    for (int j = 0; j < num_joints; ++j) {
      LocalTransform(bvh, f, j, &local_q[static_cast<size_t>(f) * num_joints + j],
                     &local_t[static_cast<size_t>(f) * num_joints + j]);
    }
  }

  // Metres per unit: given, or guessed so the standing pose spans
  // kGuessedStandingHeightM along the up axis. The standing pose is the
  // rest pose (offsets only, all channels zero: joint origins and End
  // Sites), unless that spans less than half the first frame's pose, as
  // when a skeleton's rest pose is not upright (LaFAN1's): then the first
  // frame's (a mocap take starts standing).
  double scale = options.unit_scale_m;
  if (scale == 0) {
    std::vector<Vec3> rest(num_joints), first(num_joints);
    std::vector<Quat> first_q(num_joints);
    double lo = 1e300, hi = -1e300, first_lo = 1e300, first_hi = -1e300;
    for (int j = 0; j < num_joints; ++j) {
      const BvhJoint& joint = bvh.joints[j];
      const Vec3 offset(joint.offset[0], joint.offset[1], joint.offset[2]);
      rest[j] = joint.parent < 0 ? offset : rest[joint.parent] + offset;
      lo = std::min(lo, rest[j][up]);
      hi = std::max(hi, rest[j][up]);
      const Quat& q = local_q[j];  // frame 0
      const Vec3& t = local_t[j];
      first[j] = joint.parent < 0 ? t : first[joint.parent] + first_q[joint.parent] * t;
      first_q[j] = joint.parent < 0 ? q : first_q[joint.parent] * q;
      first_lo = std::min(first_lo, first[j][up]);
      first_hi = std::max(first_hi, first[j][up]);
    }
    double span = hi - lo;
    if (first_hi - first_lo > 2 * span) span = first_hi - first_lo;
    if (!(span > 0)) {
      ThrowError("{}: cannot guess unit_scale_m: neither the rest pose nor the first frame has height along the up "
                 "axis (pass --unit-scale)",
                 bvh.source);
    }
    scale = kGuessedStandingHeightM / span;
  }

  // Output timing: T = floor(duration * fps_out) + 1 frames at k / fps_out.
  const double src_fps = SourceFps(bvh.frame_time_s);
  const double out_fps = options.target_fps > 0 ? options.target_fps : src_fps;
  const double duration_s = (n - 1) / src_fps;
  const int out_frames = static_cast<int>(std::floor(duration_s * out_fps + 1e-9)) + 1;

  HumanMotion motion;
  const size_t slash = bvh.source.find_last_of('/');
  motion.name = bvh.source.substr(slash == std::string::npos ? 0 : slash + 1);
  if (motion.name.size() > 4 && motion.name.compare(motion.name.size() - 4, 4, ".bvh") == 0) {
    motion.name.resize(motion.name.size() - 4);
  }
  motion.fps = out_fps;
  motion.num_frames = out_frames;
  for (const BvhJoint& joint : bvh.joints) {
    motion.joint_names.push_back(joint.name);
    motion.parents.push_back(joint.parent);
  }
  motion.positions.resize(static_cast<size_t>(out_frames) * num_joints * 3);
  motion.rotations.resize(static_cast<size_t>(out_frames) * num_joints * 4);

  std::vector<Quat> world_q(num_joints);
  std::vector<Vec3> world_p(num_joints);
  for (int k = 0; k < out_frames; ++k) {
    // Source position x = t * src_fps between frames i0 and i0 + 1.
    const double x = std::min(static_cast<double>(n - 1), k / out_fps * src_fps);
    const int i0 = std::min(n - 1, static_cast<int>(std::floor(x + 1e-9)));
    const int i1 = std::min(n - 1, i0 + 1);
    const double a = std::max(0.0, x - i0);
    for (int j = 0; j < num_joints; ++j) {
      const size_t s0 = static_cast<size_t>(i0) * num_joints + j;
      const size_t s1 = static_cast<size_t>(i1) * num_joints + j;
      // Translations linear, rotations slerp.
      const Vec3 t = (1.0 - a) * local_t[s0] + a * local_t[s1];
      const Quat q = a == 0 ? local_q[s0] : local_q[s0].slerp(a, local_q[s1]);
      // FK: p = p_parent + R_parent * t, R = R_parent * R_local.
      const int parent = bvh.joints[j].parent;
      if (parent < 0) {
        world_p[j] = t;
        world_q[j] = q;
      } else {
        world_p[j] = world_p[parent] + world_q[parent] * t;
        world_q[j] = world_q[parent] * q;
      }
      // Units and axes: p_heft = scale * C p, R_heft = C R C^T.
      const Vec3 p = scale * (c * world_p[j]);
      const Quat r = (cq * world_q[j] * cq.conjugate()).normalized();
      double* out_p = &motion.positions[(static_cast<size_t>(k) * num_joints + j) * 3];
      for (int i = 0; i < 3; ++i) out_p[i] = p[i];
      QuatToWxyz(r, &motion.rotations[(static_cast<size_t>(k) * num_joints + j) * 4]);
    }
  }
  return motion;
}

}  // namespace heft
