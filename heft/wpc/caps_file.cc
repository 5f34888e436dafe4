#include "heft/wpc/caps_file.h"

#include <cmath>

#include "heft/common/error.h"
#include "heft/rl/checkpoint.h"
#include "heft/sim/payload.h"

namespace heft {

config::PayloadCapsFile MakeCapsFileHeader(const SearchSettings& settings, const std::string& robot,
                                           const std::string& expert_checkpoint) {
  config::PayloadCapsFile file;
  file.set_format_version(kCapsFileFormatVersion);
  file.set_robot(robot);
  file.set_window_s(settings.window_s);
  file.set_expert_checkpoint(expert_checkpoint);
  file.set_load_grid(FormatLoadGrid(settings.grid_kg));
  file.set_ramp_s(settings.ramp_s);
  file.set_search_method(MethodName(settings.method));
  return file;
}

SearchSettings CapsFileSettings(const config::PayloadCapsFile& file, const std::string& source) {
  SearchSettings s;
  s.window_s = file.window_s();
  s.ramp_s = file.ramp_s();
  try {
    s.grid_kg = ParseLoadGrid(file.load_grid());
  } catch (const Error& e) {
    ThrowError("{}: field load_grid: {}", source, e.what());
  }
  return s;
}

void ValidateCapsFile(const config::PayloadCapsFile& file, const std::string& source) {
  if (file.format_version() != kCapsFileFormatVersion) {
    ThrowError("{}: field format_version: value {}: expected {}", source, file.format_version(),
               kCapsFileFormatVersion);
  }
  CheckCapsFileRobotAndMotions(file, source);
  if (file.expert_checkpoint().empty()) {
    ThrowError("{}: field expert_checkpoint: empty: expected the expert that labeled the caps", source);
  }
  if (!(file.window_s() > 0) || !std::isfinite(file.window_s())) {
    ThrowError("{}: field window_s: value {}: expected > 0 s", source, file.window_s());
  }
  if (!(file.ramp_s() >= 0) || !std::isfinite(file.ramp_s())) {
    ThrowError("{}: field ramp_s: value {}: expected >= 0 s", source, file.ramp_s());
  }
  const SearchSettings s = CapsFileSettings(file, source);
  for (int m = 0; m < file.motions_size(); ++m) {
    const auto& mc = file.motions(m);
    for (int w = 0; w < mc.cap_kg_size(); ++w) {
      const double cap = mc.cap_kg(w);
      bool on_grid = cap == 0.0;
      for (double c : s.grid_kg) on_grid = on_grid || std::abs(cap - c) < 1e-9;
      if (!on_grid) {
        ThrowError("{}: field motions[{}].cap_kg[{}]: value {} (motion '{}'): expected 0 or a load of load_grid '{}'",
                   source, m, w, cap, mc.motion(), file.load_grid());
      }
    }
  }
}

void WriteCapsFile(const std::string& path, const config::PayloadCapsFile& file) {
  ValidateCapsFile(file, path);
  std::string bytes;
  if (!file.SerializeToString(&bytes)) ThrowError("{}: cannot serialize the caps file", path);
  WriteFileAtomically(path, bytes);
}

config::PayloadCapsFile ReadCapsFile(const std::string& path) {
  const std::string bytes = ReadFileBytes(path);
  config::PayloadCapsFile file;
  if (!file.ParseFromString(bytes)) ThrowError("{}: not a PayloadCapsFile (protobuf parse failed)", path);
  ValidateCapsFile(file, path);
  return file;
}

}  // namespace heft
