#include "heft/common/paths.h"

#include <cstdlib>
#include <filesystem>

#ifndef HEFT_DEFAULT_SOURCE_DIR
#define HEFT_DEFAULT_SOURCE_DIR "."
#endif

namespace heft {

std::string ResolveRelativeTo(const std::string& relative_to_file, const std::string& path) {
  std::filesystem::path p(path);
  if (p.is_absolute()) return p.lexically_normal().string();
  const auto base = std::filesystem::path(relative_to_file).parent_path();
  return (base / p).lexically_normal().string();
}

std::string SourceDir() {
  if (const char* env = std::getenv("HEFT_SOURCE_DIR"); env != nullptr && *env != '\0') {
    return env;
  }
  return HEFT_DEFAULT_SOURCE_DIR;
}

std::string SourcePath(const std::string& relative) { return SourceDir() + "/" + relative; }

}  // namespace heft
