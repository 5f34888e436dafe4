// File-path helpers.
#pragma once

#include <string>

namespace heft {

// Resolves `path` relative to the directory of `relative_to_file` unless it
// is absolute.
std::string ResolveRelativeTo(const std::string& relative_to_file, const std::string& path);

// The heft source tree: $HEFT_SOURCE_DIR if set, else the compiled-in
// source directory. Used to find models/ and configs/.
std::string SourceDir();

// SourceDir() + "/" + relative.
std::string SourcePath(const std::string& relative);

}  // namespace heft
