#include "heft/motion/npz.h"

#include <zip.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <list>
#include <memory>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/motion/clip_kinematics.h"

namespace heft {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
constexpr size_t kMagicSize = 6;

// ---- little-endian byte packing (independent of the host's byte order) ----

uint64_t LoadLe(const unsigned char* p, int bytes) {
  uint64_t v = 0;
  for (int i = bytes - 1; i >= 0; --i) v = (v << 8) | p[i];
  return v;
}

void StoreLe(uint64_t v, int bytes, std::string* out) {
  for (int i = 0; i < bytes; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}

// ---- UTF-8 <-> UTF-32 for numpy's '<U' arrays ----

void AppendUtf8(uint32_t c, std::string* out) {
  if (c < 0x80) {
    out->push_back(static_cast<char>(c));
  } else if (c < 0x800) {
    out->push_back(static_cast<char>(0xc0 | (c >> 6)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3f)));
  } else if (c < 0x10000) {
    out->push_back(static_cast<char>(0xe0 | (c >> 12)));
    out->push_back(static_cast<char>(0x80 | ((c >> 6) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3f)));
  } else {
    out->push_back(static_cast<char>(0xf0 | (c >> 18)));
    out->push_back(static_cast<char>(0x80 | ((c >> 12) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | ((c >> 6) & 0x3f)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3f)));
  }
}

// Decodes UTF-8; a malformed byte is taken as a Latin-1 code point.
std::vector<uint32_t> DecodeUtf8(const std::string& s) {
  std::vector<uint32_t> out;
  for (size_t i = 0; i < s.size();) {
    const auto b = static_cast<unsigned char>(s[i]);
    int extra = b >= 0xf0 ? 3 : b >= 0xe0 ? 2 : b >= 0xc0 ? 1 : 0;
    uint32_t c = extra == 0 ? b : (b & (0x3f >> extra));
    bool ok = b < 0x80 || (b >= 0xc0 && i + extra < s.size());
    for (int k = 1; ok && k <= extra; ++k) {
      const auto cb = static_cast<unsigned char>(s[i + k]);
      ok = (cb & 0xc0) == 0x80;
      c = (c << 6) | (cb & 0x3f);
    }
    if (!ok) {
      out.push_back(b);
      ++i;
    } else {
      out.push_back(c);
      i += 1 + extra;
    }
  }
  return out;
}

// ---- dtypes ----

enum class Kind { kFloat, kInt, kUint, kBool, kUnicode, kBytes };

struct Dtype {
  Kind kind = Kind::kFloat;
  int item_bytes = 8;  // per element
  int chars = 0;       // string dtypes: characters per element
};

// Parses a numpy dtype string; returns false if heft does not support it.
bool ParseDtype(const std::string& descr, Dtype* out) {
  if (descr == "<f8") *out = {Kind::kFloat, 8, 0};
  else if (descr == "<f4") *out = {Kind::kFloat, 4, 0};
  else if (descr == "<i8") *out = {Kind::kInt, 8, 0};
  else if (descr == "<i4") *out = {Kind::kInt, 4, 0};
  else if (descr == "|u1" || descr == "<u1") *out = {Kind::kUint, 1, 0};
  else if (descr == "|b1") *out = {Kind::kBool, 1, 0};
  else if (descr.size() >= 3 && (descr.compare(0, 2, "<U") == 0 || descr.compare(0, 2, "|S") == 0)) {
    const std::string digits = descr.substr(2);
    if (digits.empty() || digits.size() > 6 ||
        !std::all_of(digits.begin(), digits.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      return false;
    }
    const int n = std::stoi(digits);
    const bool unicode = descr[1] == 'U';
    *out = {unicode ? Kind::kUnicode : Kind::kBytes, unicode ? 4 * n : n, n};
  } else {
    return false;
  }
  return true;
}

// ---- the header dict: {'descr': '<f8', 'fortran_order': False, 'shape': (2, 3), } ----

struct Header {
  std::string descr;
  bool has_descr = false, has_order = false, has_shape = false;
  bool fortran_order = false;
  std::vector<int64_t> shape;
};

class HeaderParser {
 public:
  HeaderParser(const std::string& text, const std::string& source) : s_(text), source_(source) {}

  Header Parse() {
    Header h;
    Expect('{');
    while (true) {
      SkipSpace();
      if (Peek() == '}') break;
      const std::string key = ParseString();
      Expect(':');
      SkipSpace();
      if (key == "descr") {
        if (Peek() != '\'' && Peek() != '"') Fail("'descr' must be a string (structured dtypes are not supported)");
        h.descr = ParseString();
        h.has_descr = true;
      } else if (key == "fortran_order") {
        h.fortran_order = ParseBool();
        h.has_order = true;
      } else if (key == "shape") {
        h.shape = ParseTuple();
        h.has_shape = true;
      } else {
        Fail("unknown header key '" + key + "'");
      }
      SkipSpace();
      if (Peek() == ',') {
        ++i_;
        continue;
      }
      if (Peek() == '}') break;
      Fail("expected ',' or '}'");
    }
    if (!h.has_descr || !h.has_order || !h.has_shape) {
      Fail("header lacks 'descr', 'fortran_order' or 'shape'");
    }
    return h;
  }

 private:
  [[noreturn]] void Fail(const std::string& what) const {
    ThrowError("{}: bad .npy header at character {}: {} (header: {})", source_, i_, what, s_);
  }
  char Peek() const { return i_ < s_.size() ? s_[i_] : '\0'; }
  void SkipSpace() {
    while (i_ < s_.size() && (s_[i_] == ' ' || s_[i_] == '\t' || s_[i_] == '\n')) ++i_;
  }
  void Expect(char c) {
    SkipSpace();
    if (Peek() != c) Fail(std::string("expected '") + c + "'");
    ++i_;
  }
  std::string ParseString() {
    SkipSpace();
    const char quote = Peek();
    if (quote != '\'' && quote != '"') Fail("expected a quoted string");
    const size_t end = s_.find(quote, i_ + 1);
    if (end == std::string::npos) Fail("unterminated string");
    std::string out = s_.substr(i_ + 1, end - i_ - 1);
    i_ = end + 1;
    return out;
  }
  bool ParseBool() {
    if (s_.compare(i_, 4, "True") == 0) {
      i_ += 4;
      return true;
    }
    if (s_.compare(i_, 5, "False") == 0) {
      i_ += 5;
      return false;
    }
    Fail("expected True or False");
  }
  std::vector<int64_t> ParseTuple() {
    std::vector<int64_t> dims;
    Expect('(');
    while (true) {
      SkipSpace();
      if (Peek() == ')') break;
      if (Peek() < '0' || Peek() > '9') Fail("expected a dimension");
      int64_t v = 0;
      while (Peek() >= '0' && Peek() <= '9') {
        v = v * 10 + (Peek() - '0');
        if (v > (int64_t{1} << 40)) Fail("dimension too large");
        ++i_;
      }
      // Python 2 numpy wrote long dimensions as "3L".
      if (Peek() == 'L') ++i_;
      dims.push_back(v);
      SkipSpace();
      if (Peek() == ',') {
        ++i_;
        continue;
      }
      if (Peek() != ')') Fail("expected ',' or ')'");
    }
    ++i_;
    return dims;
  }

  const std::string& s_;
  const std::string& source_;
  size_t i_ = 0;
};

std::string ShapeOf(const std::vector<int64_t>& shape) {
  std::string s = "(";
  for (size_t i = 0; i < shape.size(); ++i) {
    s += std::to_string(shape[i]);
    if (i + 1 < shape.size() || shape.size() == 1) s += ",";
    if (i + 1 < shape.size()) s += " ";
  }
  return s + ")";
}

// ---- libzip helpers ----

std::string ZipErrorString(int code) {
  zip_error_t error;
  zip_error_init_with_code(&error, code);
  std::string s = zip_error_strerror(&error);
  zip_error_fini(&error);
  return s;
}

struct ZipCloser {
  void operator()(zip_t* z) const {
    if (z) zip_discard(z);
  }
};
using ZipPtr = std::unique_ptr<zip_t, ZipCloser>;

// ---- Clip <-> arrays ----

NpyArray Doubles(std::vector<int64_t> shape, std::vector<double> values) {
  NpyArray a;
  a.descr = "<f8";
  a.shape = std::move(shape);
  a.values = std::move(values);
  return a;
}

NpyArray Strings(std::vector<std::string> strings) {
  NpyArray a;
  a.descr = "<U0";
  a.shape = {static_cast<int64_t>(strings.size())};
  a.strings = std::move(strings);
  return a;
}

// One array of a file being read, with checks that name the file and array.
class ArrayReader {
 public:
  ArrayReader(const std::string& path, const NpzArrays& arrays) : path_(path), arrays_(arrays) {}

  bool Has(const std::string& name) const { return arrays_.count(name) > 0; }

  const NpyArray& Get(const std::string& name) const {
    auto it = arrays_.find(name);
    if (it == arrays_.end()) {
      std::string have;
      for (const auto& [n, a] : arrays_) have += (have.empty() ? "" : ", ") + n;
      ThrowError("{}: missing array '{}' (the file has: {})", path_, name, have.empty() ? "nothing" : have);
    }
    return it->second;
  }

  // A numeric array of rank `rank` whose dimensions equal `dims` where
  // `dims[i]` >= 0. `expected` describes the shape for the message.
  const NpyArray& Numeric(const std::string& name, const std::vector<int64_t>& dims,
                          const std::string& expected) const {
    const NpyArray& a = Get(name);
    if (a.is_string()) ThrowError("{}: array '{}': dtype {} is a string type, expected a number type", path_, name, a.descr);
    bool ok = a.shape.size() == dims.size();
    for (size_t i = 0; ok && i < dims.size(); ++i) ok = dims[i] < 0 || a.shape[i] == dims[i];
    if (!ok) ThrowError("{}: array '{}': shape {}, expected {}", path_, name, a.ShapeString(), expected);
    return a;
  }

  const NpyArray& StringList(const std::string& name) const {
    const NpyArray& a = Get(name);
    if (!a.is_string()) ThrowError("{}: array '{}': dtype {}, expected a string type (<U or |S)", path_, name, a.descr);
    if (a.shape.size() != 1) ThrowError("{}: array '{}': shape {}, expected (N,)", path_, name, a.ShapeString());
    return a;
  }

  const std::string& path() const { return path_; }

 private:
  const std::string& path_;
  const NpzArrays& arrays_;
};

}  // namespace

int64_t NpyArray::size() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::string NpyArray::ShapeString() const { return ShapeOf(shape); }

NpyArray ParseNpy(const std::string& bytes, const std::string& source_name) {
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  if (bytes.size() < kMagicSize + 4 || bytes.compare(0, kMagicSize, kMagic, kMagicSize) != 0) {
    ThrowError("{}: not an .npy array (bad magic; {} bytes)", source_name, bytes.size());
  }
  // Version 1.0 has a 2-byte header length, 2.0 and 3.0 a 4-byte one.
  const int major = p[6];
  if (major < 1 || major > 3) ThrowError("{}: unsupported .npy format version {}.{}", source_name, major, int{p[7]});
  const int len_bytes = major == 1 ? 2 : 4;
  const size_t header_start = kMagicSize + 2 + len_bytes;
  if (bytes.size() < header_start) ThrowError("{}: truncated .npy header", source_name);
  const size_t header_len = LoadLe(p + kMagicSize + 2, len_bytes);
  if (bytes.size() < header_start + header_len) {
    ThrowError("{}: truncated .npy header ({} bytes declared, {} present)", source_name, header_len,
               bytes.size() - header_start);
  }
  const std::string text = bytes.substr(header_start, header_len);
  const Header h = HeaderParser(text, source_name).Parse();
  if (h.fortran_order) {
    ThrowError("{}: fortran_order is True; heft reads C-order arrays only (save with np.ascontiguousarray)",
               source_name);
  }
  Dtype dt;
  if (!ParseDtype(h.descr, &dt)) {
    ThrowError("{}: unsupported dtype '{}' (expected <f8, <f4, <i8, <i4, |u1, |b1, <U<n> or |S<n>)", source_name,
               h.descr);
  }

  NpyArray a;
  a.descr = h.descr;
  a.shape = h.shape;
  const int64_t n = a.size();
  const size_t data_start = header_start + header_len;
  const size_t expected = static_cast<size_t>(n) * static_cast<size_t>(dt.item_bytes);
  if (bytes.size() - data_start != expected) {
    ThrowError("{}: data has {} bytes, expected {} for shape {} of dtype {}", source_name, bytes.size() - data_start,
               expected, a.ShapeString(), h.descr);
  }
  const unsigned char* d = p + data_start;
  if (dt.kind == Kind::kUnicode || dt.kind == Kind::kBytes) {
    a.strings.resize(n);
    const int unit = dt.kind == Kind::kUnicode ? 4 : 1;
    for (int64_t i = 0; i < n; ++i) {
      std::string& s = a.strings[i];
      for (int c = 0; c < dt.chars; ++c) {
        const uint32_t code = static_cast<uint32_t>(LoadLe(d + i * dt.item_bytes + c * unit, unit));
        if (code == 0) break;  // numpy pads with NULs
        if (unit == 1) s.push_back(static_cast<char>(code));
        else AppendUtf8(code, &s);
      }
    }
    return a;
  }
  a.values.resize(n);
  for (int64_t i = 0; i < n; ++i) {
    const uint64_t raw = LoadLe(d + i * dt.item_bytes, dt.item_bytes);
    double v = 0.0;
    switch (dt.kind) {
      case Kind::kFloat:
        if (dt.item_bytes == 8) {
          std::memcpy(&v, &raw, 8);
        } else {
          const auto bits = static_cast<uint32_t>(raw);
          float f;
          std::memcpy(&f, &bits, 4);
          v = f;
        }
        break;
      case Kind::kInt:
        v = dt.item_bytes == 8 ? static_cast<double>(static_cast<int64_t>(raw))
                               : static_cast<double>(static_cast<int32_t>(static_cast<uint32_t>(raw)));
        break;
      case Kind::kUint:
        v = static_cast<double>(raw);
        break;
      case Kind::kBool:
        v = raw != 0 ? 1.0 : 0.0;
        break;
      default:
        break;
    }
    a.values[i] = v;
  }
  return a;
}

std::string SerializeNpy(const NpyArray& array) {
  std::string descr = array.descr;
  Dtype dt;
  // "<U0" / "|S0": widen to the longest string (at least 1, as numpy does).
  if (descr == "<U0" || descr == "|S0") {
    size_t longest = 1;
    for (const auto& s : array.strings) {
      longest = std::max(longest, descr[1] == 'U' ? DecodeUtf8(s).size() : s.size());
    }
    descr = descr.substr(0, 2) + std::to_string(longest);
  }
  if (!ParseDtype(descr, &dt)) ThrowError("npy: cannot write dtype '{}'", descr);
  const int64_t n = array.size();
  const bool strings = dt.kind == Kind::kUnicode || dt.kind == Kind::kBytes;
  const size_t have = strings ? array.strings.size() : array.values.size();
  if (static_cast<int64_t>(have) != n) {
    ThrowError("npy: array of shape {} needs {} values, has {}", ShapeOf(array.shape), n, have);
  }

  // Header: magic, version 1.0, length, dict padded with spaces and a
  // newline so that the data starts at a multiple of 64 bytes.
  std::string dict = "{'descr': '" + descr + "', 'fortran_order': False, 'shape': " + ShapeOf(array.shape) + ", }";
  const size_t prefix = kMagicSize + 2 + 2;
  size_t total = prefix + dict.size() + 1;
  total = (total + 63) / 64 * 64;
  dict.append(total - prefix - dict.size() - 1, ' ');
  dict.push_back('\n');
  if (dict.size() > 0xffff) ThrowError("npy: header of {} bytes is too long for format 1.0", dict.size());

  std::string out(kMagic, kMagicSize);
  out.push_back('\x01');
  out.push_back('\x00');
  StoreLe(dict.size(), 2, &out);
  out += dict;
  out.reserve(out.size() + static_cast<size_t>(n) * dt.item_bytes);
  for (int64_t i = 0; i < n; ++i) {
    if (strings) {
      const std::string& s = array.strings[i];
      std::vector<uint32_t> codes;
      if (dt.kind == Kind::kUnicode) {
        codes = DecodeUtf8(s);
      } else {
        for (char c : s) codes.push_back(static_cast<unsigned char>(c));
      }
      if (static_cast<int>(codes.size()) > dt.chars) {
        ThrowError("npy: string '{}' is longer than dtype {} allows", s, descr);
      }
      codes.resize(dt.chars, 0);
      for (uint32_t c : codes) StoreLe(c, dt.kind == Kind::kUnicode ? 4 : 1, &out);
      continue;
    }
    const double v = array.values[i];
    uint64_t raw = 0;
    switch (dt.kind) {
      case Kind::kFloat:
        if (dt.item_bytes == 8) {
          std::memcpy(&raw, &v, 8);
        } else {
          const float f = static_cast<float>(v);
          uint32_t bits;
          std::memcpy(&bits, &f, 4);
          raw = bits;
        }
        break;
      case Kind::kInt:
        raw = static_cast<uint64_t>(static_cast<int64_t>(std::llround(v)));
        break;
      case Kind::kUint:
      case Kind::kBool:
        if (!(v >= 0.0 && v <= 255.0)) ThrowError("npy: value {} does not fit dtype {}", v, descr);
        raw = static_cast<uint64_t>(std::lround(v));
        if (dt.kind == Kind::kBool) raw = raw != 0;
        break;
      default:
        break;
    }
    StoreLe(raw, dt.item_bytes, &out);
  }
  return out;
}

NpzArrays ReadNpzArrays(const std::string& path) {
  int code = 0;
  ZipPtr z(zip_open(path.c_str(), ZIP_RDONLY | ZIP_CHECKCONS, &code));
  if (!z) {
    if (!std::filesystem::exists(path)) ThrowError("{}: cannot open npz: no such file", path);
    ThrowError("{}: not a readable npz (zip) archive: {}", path, ZipErrorString(code));
  }
  NpzArrays arrays;
  const zip_int64_t entries = zip_get_num_entries(z.get(), 0);
  for (zip_int64_t i = 0; i < entries; ++i) {
    zip_stat_t st;
    if (zip_stat_index(z.get(), i, 0, &st) != 0) {
      ThrowError("{}: corrupt npz archive: entry {}: {}", path, i, zip_strerror(z.get()));
    }
    std::string name = st.name ? st.name : "";
    if (name.empty() || name.back() == '/') continue;
    if (name.size() > 4 && name.compare(name.size() - 4, 4, ".npy") == 0) name.resize(name.size() - 4);
    zip_file_t* f = zip_fopen_index(z.get(), i, 0);
    if (!f) ThrowError("{}: corrupt npz archive: array '{}': {}", path, name, zip_strerror(z.get()));
    std::string bytes(static_cast<size_t>(st.size), '\0');
    // zip_fread may return less than asked; read until done, EOF or error.
    zip_uint64_t got = 0;
    std::string read_error;
    while (got < st.size) {
      const zip_int64_t n = zip_fread(f, bytes.data() + got, st.size - got);
      if (n < 0) read_error = zip_file_strerror(f);
      if (n == 0) read_error = "unexpected end of data";
      if (n <= 0) break;
      got += static_cast<zip_uint64_t>(n);
    }
    const bool complete = got == st.size;
    const int close_code = zip_fclose(f);
    if (!complete) {
      ThrowError("{}: corrupt npz archive: array '{}': read {} of {} bytes: {}", path, name, got, st.size, read_error);
    }
    if (close_code != 0) {
      ThrowError("{}: corrupt npz archive: array '{}': {}", path, name, ZipErrorString(close_code));
    }
    arrays[name] = ParseNpy(bytes, fmt::format("{}: array '{}'", path, name));
  }
  return arrays;
}

void WriteNpzArrays(const std::string& path, const NpzArrays& arrays) {
  int code = 0;
  ZipPtr z(zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &code));
  if (!z) ThrowError("{}: cannot create npz: {}", path, ZipErrorString(code));
  // libzip reads the buffers at zip_close, so they live until then (a list
  // keeps their addresses stable).
  std::list<std::string> buffers;
  for (const auto& [name, array] : arrays) {
    try {
      buffers.push_back(SerializeNpy(array));
    } catch (const Error& e) {
      ThrowError("{}: array '{}': {}", path, name, e.what());
    }
    const std::string& b = buffers.back();
    zip_source_t* src = zip_source_buffer(z.get(), b.data(), b.size(), 0);
    if (!src) ThrowError("{}: cannot add array '{}': {}", path, name, zip_strerror(z.get()));
    if (zip_file_add(z.get(), (name + ".npy").c_str(), src, ZIP_FL_OVERWRITE | ZIP_FL_ENC_UTF_8) < 0) {
      zip_source_free(src);
      ThrowError("{}: cannot add array '{}': {}", path, name, zip_strerror(z.get()));
    }
  }
  if (zip_close(z.get()) != 0) ThrowError("{}: cannot write npz: {}", path, zip_strerror(z.get()));
  z.release();
}

void WriteNpz(const std::string& path, const Clip& clip, const std::string& root_body_name) {
  try {
    clip.Validate();
  } catch (const Error& e) {
    ThrowError("{}: cannot write an invalid clip: {}", path, e.what());
  }
  const int64_t t = clip.num_frames, nj = clip.num_joints(), nb = clip.num_bodies(), nb1 = nb + 1;
  NpzArrays arrays;
  arrays["fps"] = Doubles({1}, {clip.fps});
  arrays["joint_pos"] = Doubles({t, nj}, clip.joint_pos);
  arrays["joint_vel"] = Doubles({t, nj}, clip.joint_vel);
  // Body arrays: the root as body 0, then the keypoint bodies.
  auto bodies = [&](const std::vector<double>& root, const std::vector<double>& body, int64_t width) {
    std::vector<double> out(t * nb1 * width);
    for (int64_t f = 0; f < t; ++f) {
      std::copy_n(root.begin() + f * width, width, out.begin() + f * nb1 * width);
      std::copy_n(body.begin() + f * nb * width, nb * width, out.begin() + (f * nb1 + 1) * width);
    }
    return Doubles({t, nb1, width}, std::move(out));
  };
  arrays["body_pos_w"] = bodies(clip.root_pos, clip.body_pos, 3);
  arrays["body_quat_w"] = bodies(clip.root_quat, clip.body_quat, 4);
  arrays["body_lin_vel_w"] = bodies(clip.root_lin_vel, clip.body_lin_vel, 3);
  arrays["body_ang_vel_w"] = bodies(clip.root_ang_vel, clip.body_ang_vel, 3);
  arrays["joint_names"] = Strings(clip.joint_names);
  std::vector<std::string> body_names{root_body_name};
  body_names.insert(body_names.end(), clip.body_names.begin(), clip.body_names.end());
  arrays["body_names"] = Strings(std::move(body_names));
  NpyArray contact;
  contact.descr = "|u1";
  contact.shape = {t, 2};
  contact.values.assign(clip.foot_contact.begin(), clip.foot_contact.end());
  arrays["foot_contact"] = std::move(contact);
  WriteNpzArrays(path, arrays);
}

namespace {

// Isaac Lab's G1 (29 DoF) joint order: breadth first through the USD tree,
// left before right (the order BeyondMimic's and GMR's npz files, and
// HEFT's policy, use; heft's own is the MJCF actuator order, docs/robots.md).
const std::vector<std::string> kIsaacLabG1Joints = {
    "left_hip_pitch_joint",       "right_hip_pitch_joint",     "waist_yaw_joint",
    "left_hip_roll_joint",        "right_hip_roll_joint",      "waist_roll_joint",
    "left_hip_yaw_joint",         "right_hip_yaw_joint",       "waist_pitch_joint",
    "left_knee_joint",            "right_knee_joint",          "left_shoulder_pitch_joint",
    "right_shoulder_pitch_joint", "left_ankle_pitch_joint",    "right_ankle_pitch_joint",
    "left_shoulder_roll_joint",   "right_shoulder_roll_joint", "left_ankle_roll_joint",
    "right_ankle_roll_joint",     "left_shoulder_yaw_joint",   "right_shoulder_yaw_joint",
    "left_elbow_joint",           "right_elbow_joint",         "left_wrist_roll_joint",
    "right_wrist_roll_joint",     "left_wrist_pitch_joint",    "right_wrist_pitch_joint",
    "left_wrist_yaw_joint",       "right_wrist_yaw_joint"};

bool IsG1(const RobotModel& robot) {
  if (robot.num_joints() != static_cast<int>(kIsaacLabG1Joints.size())) return false;
  for (const auto& n : kIsaacLabG1Joints) {
    if (std::find(robot.joint_names().begin(), robot.joint_names().end(), n) == robot.joint_names().end()) {
      return false;
    }
  }
  return true;
}

// Every frame's joints (clip joint j from the file's column joint_src[j])
// and root (the file's body 0) into `clip`, allocated for the file's frames.
void CopyJointsAndRoot(const NpyArray& jp, const NpyArray& jv, const NpyArray& bp, const NpyArray& bq,
                       const NpyArray& bl, const NpyArray& ba, const std::vector<int64_t>& joint_src, Clip* clip) {
  const int64_t t = jp.shape[0], file_nj = jp.shape[1], file_nb = bp.shape[1], nj = clip->num_joints();
  for (int64_t f = 0; f < t; ++f) {
    for (int64_t j = 0; j < nj; ++j) {
      clip->joint_pos[f * nj + j] = jp.values[f * file_nj + joint_src[j]];
      clip->joint_vel[f * nj + j] = jv.values[f * file_nj + joint_src[j]];
    }
    std::copy_n(&bp.values[f * file_nb * 3], 3, &clip->root_pos[f * 3]);
    std::copy_n(&bq.values[f * file_nb * 4], 4, &clip->root_quat[f * 4]);
    std::copy_n(&bl.values[f * file_nb * 3], 3, &clip->root_lin_vel[f * 3]);
    std::copy_n(&ba.values[f * file_nb * 3], 3, &clip->root_ang_vel[f * 3]);
  }
}

// Reads a G1 file without names laid out as `order` (the joint names in the
// file's column order; body k + 1 is joint k's child link, "<joint minus
// _joint>_link"): the joints permuted into the robot's order, the root from
// body 0 (the pelvis), the keypoints by forward kinematics on heft's model
// (Isaac Lab's bodies have no head or hand markers), the file's joint and
// root velocities kept. *mismatch_m: the largest distance, over frames,
// between a keypoint that is one of the file's links and that link's
// position in the file (how well the layout fits the file).
Clip ReadG1NpzInOrder(const std::string& path, const RobotModel& robot, const std::vector<std::string>& order,
                      const std::string& name, double fps, const NpyArray& jp, const NpyArray& jv,
                      const NpyArray& bp, const NpyArray& bq, const NpyArray& bl, const NpyArray& ba,
                      double* mismatch_m) {
  const int64_t t = jp.shape[0], nj = robot.num_joints(), file_nb = bp.shape[1];
  std::vector<int64_t> src(static_cast<size_t>(nj));
  for (int64_t j = 0; j < nj; ++j) {
    src[j] = std::find(order.begin(), order.end(), robot.joint_names()[j]) - order.begin();
  }
  Clip clip;
  clip.name = name;
  clip.fps = fps;
  clip.joint_names = robot.joint_names();
  clip.body_names = robot.keypoint_names();
  clip.Allocate(static_cast<int>(t));
  CopyJointsAndRoot(jp, jv, bp, bq, bl, ba, src, &clip);
  ClipKinematicsOptions options;
  options.differentiate_velocities = false;
  ComputeClipKinematics(robot, &clip, options);
  *mismatch_m = 0;
  int compared = 0;
  const int nb = clip.num_bodies();
  for (int k = 0; k < nb; ++k) {
    std::string link = robot.keypoint_names()[k];
    int64_t b = -1;
    for (size_t j = 0; j < order.size(); ++j) {
      std::string joint = order[j];
      if (joint.size() > 6 && joint.compare(joint.size() - 6, 6, "_joint") == 0) joint.resize(joint.size() - 6);
      if (joint + "_link" == link) b = static_cast<int64_t>(j) + 1;
    }
    if (b < 0) continue;
    ++compared;
    for (int64_t f = 0; f < t; ++f) {
      const double* file = &bp.values[(f * file_nb + b) * 3];
      const double* fk = &clip.body_pos[(f * nb + k) * 3];
      *mismatch_m = std::max(*mismatch_m, std::hypot(file[0] - fk[0], file[1] - fk[1], file[2] - fk[2]));
    }
  }
  if (compared == 0) *mismatch_m = 1e9;
  return clip;
}

// A file's layout fits when its links lie within this of heft's forward
// kinematics (float32 files, and Isaac Lab's model against heft's).
constexpr double kLayoutFitM = 0.02;

}  // namespace

Clip ReadNpz(const std::string& path, const RobotModel* robot) {
  const NpzArrays arrays = ReadNpzArrays(path);
  const ArrayReader r(path, arrays);

  // fps: a scalar, 0-d or shape (1,); int dtypes are accepted.
  const NpyArray& fps = r.Get("fps");
  if (fps.is_string() || fps.size() != 1 || fps.shape.size() > 1) {
    ThrowError("{}: array 'fps': dtype {} shape {}, expected a number of shape () or (1,)", path, fps.descr,
               fps.ShapeString());
  }
  if (!(fps.values[0] > 0.0) || !std::isfinite(fps.values[0])) {
    ThrowError("{}: array 'fps': value {} (must be > 0)", path, fps.values[0]);
  }

  const NpyArray& jp = r.Numeric("joint_pos", {-1, -1}, "(T, J)");
  const int64_t t = jp.shape[0], file_nj = jp.shape[1];
  if (t < 1) ThrowError("{}: array 'joint_pos': shape {} has no frames", path, jp.ShapeString());
  const NpyArray& bp = r.Numeric("body_pos_w", {t, -1, 3}, fmt::format("({}, B, 3) (T from joint_pos)", t));
  const int64_t file_nb = bp.shape[1];
  if (file_nb < 1) ThrowError("{}: array 'body_pos_w': shape {} has no root body", path, bp.ShapeString());
  const std::string jshape = fmt::format("({}, {}) as joint_pos", t, file_nj);
  const NpyArray& jv = r.Numeric("joint_vel", {t, file_nj}, jshape);
  auto body_shape = [&](int w) { return fmt::format("({}, {}, {}) (T, B from body_pos_w)", t, file_nb, w); };
  const NpyArray& bq = r.Numeric("body_quat_w", {t, file_nb, 4}, body_shape(4));
  const NpyArray& bl = r.Numeric("body_lin_vel_w", {t, file_nb, 3}, body_shape(3));
  const NpyArray& ba = r.Numeric("body_ang_vel_w", {t, file_nb, 3}, body_shape(3));

  // Names from the file (checked against the array shapes).
  std::vector<std::string> file_joints, file_bodies;
  if (r.Has("joint_names")) {
    file_joints = r.StringList("joint_names").strings;
    if (static_cast<int64_t>(file_joints.size()) != file_nj) {
      ThrowError("{}: array 'joint_names': {} names, but joint_pos has {} columns", path, file_joints.size(), file_nj);
    }
  }
  if (r.Has("body_names")) {
    file_bodies = r.StringList("body_names").strings;
    if (static_cast<int64_t>(file_bodies.size()) != file_nb) {
      ThrowError("{}: array 'body_names': {} names, but body_pos_w has {} bodies", path, file_bodies.size(), file_nb);
    }
  }

  // Column of each output joint and index of each output body (after the root).
  std::vector<int64_t> joint_src, body_src;
  Clip clip;
  clip.name = std::filesystem::path(path).stem().string();
  clip.fps = fps.values[0];
  // BeyondMimic's and GMR's G1 files carry no names: Isaac Lab's G1 order,
  // 29 joints and 30 bodies (the pelvis, then each joint's child link).
  // The file's foot_contact if it has one, else (relabel_contacts) labels
  // from the foot keypoints; then the clip's own checks.
  auto finish = [&](Clip read, bool relabel_contacts) {
    const int64_t nb = read.num_bodies();
    if (r.Has("foot_contact")) {
      const NpyArray& fc = r.Numeric("foot_contact", {t, 2}, fmt::format("({}, 2)", t));
      for (int64_t i = 0; i < 2 * t; ++i) read.foot_contact[i] = fc.values[i] != 0.0 ? 1 : 0;
    } else if (relabel_contacts) {
      // Same rule and defaults as ComputeClipKinematics: near the foot's
      // lowest height and slow horizontally.
      constexpr double kContactHeightM = 0.04, kContactSpeedMps = 0.3;
      for (int side = 0; side < 2; ++side) {
        const int k = robot->foot_keypoints()[side];
        double lowest = 1e9;
        for (int64_t f = 0; f < t; ++f) lowest = std::min(lowest, read.body_pos[(f * nb + k) * 3 + 2]);
        for (int64_t f = 0; f < t; ++f) {
          const double* p = &read.body_pos[(f * nb + k) * 3];
          const double* v = &read.body_lin_vel[(f * nb + k) * 3];
          read.foot_contact[2 * f + side] =
              (p[2] - lowest < kContactHeightM && std::hypot(v[0], v[1]) < kContactSpeedMps) ? 1 : 0;
        }
      }
    }

    try {
      read.Validate();
    } catch (const Error& e) {
      ThrowError("{}: {}", path, e.what());
    }
    return read;
  };
  // Which layout it is shows in its bodies: the one whose links match
  // heft's forward kinematics; MuJoCo's (the MJCF) order has the same shapes.
  if (robot && file_joints.empty() && file_bodies.empty() && file_nj == static_cast<int64_t>(kIsaacLabG1Joints.size()) &&
      file_nb == static_cast<int64_t>(kIsaacLabG1Joints.size()) + 1 && IsG1(*robot)) {
    double isaac_m = 0, mjcf_m = 0;
    Clip isaac = ReadG1NpzInOrder(path, *robot, kIsaacLabG1Joints, clip.name, fps.values[0], jp, jv, bp, bq, bl, ba,
                                  &isaac_m);
    Clip mjcf = ReadG1NpzInOrder(path, *robot, robot->joint_names(), clip.name, fps.values[0], jp, jv, bp, bq, bl,
                                 ba, &mjcf_m);
    const bool isaac_fits = isaac_m < kLayoutFitM, mjcf_fits = mjcf_m < kLayoutFitM;
    if (isaac_fits == mjcf_fits) {
      ThrowError("{}: no joint_names or body_names, and the bodies fit {} of the two G1 layouts (Isaac Lab's order: "
                 "links {:.3f} m from heft's kinematics; the MJCF order: {:.3f} m): add 'joint_names' and "
                 "'body_names' arrays",
                 path, isaac_fits ? "both" : "neither", isaac_m, mjcf_m);
    }
    clip = isaac_fits ? std::move(isaac) : std::move(mjcf);
    GetLogger("motion")->info("{}: no joint or body names: read in {} (its links within {:.4f} m of heft's kinematics)",
                              path, isaac_fits ? "Isaac Lab's G1 order (BeyondMimic's layout)" : "the MJCF's G1 order",
                              isaac_fits ? isaac_m : mjcf_m);
    // ComputeClipKinematics labeled the contacts already.
    return finish(std::move(clip), /*relabel_contacts=*/false);
  }
  if (robot) {
    const int rj = robot->num_joints(), rb = robot->num_keypoints();
    clip.joint_names = robot->joint_names();
    clip.body_names = robot->keypoint_names();
    if (file_joints.empty()) {
      if (file_nj != rj) {
        ThrowError("{}: array 'joint_pos': shape {}, expected ({}, {}) for robot {} ({} joints; the file has no "
                   "joint_names: add 'joint_names' and 'body_names' arrays and heft picks its joints by name)",
                   path, jp.ShapeString(), t, rj, robot->name(), rj);
      }
      for (int j = 0; j < rj; ++j) joint_src.push_back(j);
    } else {
      for (const auto& n : robot->joint_names()) {
        auto it = std::find(file_joints.begin(), file_joints.end(), n);
        if (it == file_joints.end()) {
          ThrowError("{}: array 'joint_names': lacks joint '{}' of robot {} ({} names in the file)", path, n,
                     robot->name(), file_joints.size());
        }
        joint_src.push_back(it - file_joints.begin());
      }
    }
    if (file_bodies.empty()) {
      if (file_nb != rb + 1) {
        ThrowError("{}: array 'body_pos_w': shape {}, expected ({}, {}, 3) for robot {} (root + {} keypoints) or, "
                   "for G1, Isaac Lab's 30 bodies: the file has no body_names; add 'body_names' (and 'joint_names') "
                   "arrays naming them, and heft picks its bodies and joints by name",
                   path, bp.ShapeString(), t, rb + 1, robot->name(), rb);
      }
      for (int b = 0; b < rb; ++b) body_src.push_back(b + 1);
    } else {
      for (const auto& n : robot->keypoint_names()) {
        auto it = std::find(file_bodies.begin() + 1, file_bodies.end(), n);
        if (it == file_bodies.end()) {
          ThrowError("{}: array 'body_names': lacks keypoint body '{}' of robot {}", path, n, robot->name());
        }
        body_src.push_back(it - file_bodies.begin());
      }
    }
  } else {
    for (int64_t j = 0; j < file_nj; ++j) {
      joint_src.push_back(j);
      clip.joint_names.push_back(file_joints.empty() ? fmt::format("joint_{}", j) : file_joints[j]);
    }
    for (int64_t b = 1; b < file_nb; ++b) {
      body_src.push_back(b);
      clip.body_names.push_back(file_bodies.empty() ? fmt::format("body_{}", b) : file_bodies[b]);
    }
  }

  clip.Allocate(static_cast<int>(t));
  const int64_t nb = clip.num_bodies();
  CopyJointsAndRoot(jp, jv, bp, bq, bl, ba, joint_src, &clip);
  for (int64_t f = 0; f < t; ++f) {
    for (int64_t b = 0; b < nb; ++b) {
      const int64_t s = f * file_nb + body_src[b], o = f * nb + b;
      std::copy_n(&bp.values[s * 3], 3, &clip.body_pos[o * 3]);
      std::copy_n(&bq.values[s * 4], 4, &clip.body_quat[o * 4]);
      std::copy_n(&bl.values[s * 3], 3, &clip.body_lin_vel[o * 3]);
      std::copy_n(&ba.values[s * 3], 3, &clip.body_ang_vel[o * 3]);
    }
  }

  return finish(std::move(clip), /*relabel_contacts=*/robot != nullptr);
}

}  // namespace heft
