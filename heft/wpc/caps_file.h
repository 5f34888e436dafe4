// WPC caps files (config::PayloadCapsFile, binary protobuf): per motion,
// per window, the cap Algorithm 1 found, with the robot, expert and search
// settings that produced it. Training reads them through payload.caps_file
// (LoadWindowCaps in heft/sim/payload.h).
#pragma once

#include <string>

#include "heft/env.pb.h"
#include "heft/wpc/window_search.h"

namespace heft {

constexpr int kCapsFileFormatVersion = 1;

// A file with the settings filled in and no motions yet.
config::PayloadCapsFile MakeCapsFileHeader(const SearchSettings& settings, const std::string& robot,
                                           const std::string& expert_checkpoint);

// Checks a caps file: format_version 1, a robot and an expert named,
// window_s > 0, ramp_s >= 0, a load_grid that ParseLoadGrid accepts,
// motions named, non-empty and unique, and every cap either 0 or a grid
// load (Algorithm 1 gives nothing else). Throws heft::Error "SOURCE: field
// F: value V: expected ..." on the first problem.
void ValidateCapsFile(const config::PayloadCapsFile& file, const std::string& source);

// Validates, then writes atomically (temp file, fsync, rename): readers see
// the old file or the new one. Throws heft::Error naming the path.
void WriteCapsFile(const std::string& path, const config::PayloadCapsFile& file);

// Reads and validates. Throws heft::Error naming the path on a missing,
// unparsable or invalid file.
config::PayloadCapsFile ReadCapsFile(const std::string& path);

// The settings a caps file records (its method is not recorded: the
// default, kLinear, is returned). Throws heft::Error naming `source` on a
// malformed load_grid.
SearchSettings CapsFileSettings(const config::PayloadCapsFile& file, const std::string& source);

}  // namespace heft
