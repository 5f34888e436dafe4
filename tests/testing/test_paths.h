// Paths for tests: the source tree and a per-test temporary directory.
#pragma once

#include <filesystem>
#include <functional>
#include <string>

#include <unistd.h>

#include "heft/common/error.h"
#include "heft/common/paths.h"

namespace heft::testing {

// The message of the heft::Error that `fn` throws, or "" if it throws none.
inline std::string ErrorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

inline std::string RobotSpec(const std::string& name) {
  return SourcePath("configs/robots/" + name + ".textproto");
}

// A fresh directory under the system temp dir, removed by the destructor.
class TempDir {
 public:
  TempDir() {
    static int counter = 0;
    path_ = std::filesystem::temp_directory_path() /
            ("heft_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string File(const std::string& name) const { return (path_ / name).string(); }
  std::string path() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace heft::testing
