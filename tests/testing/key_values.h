// "a=1 b=two c" -> {a: 1, b: two}: the key=value words of one line (words
// without '=' are skipped). For summary lines and child-process specs.
#pragma once

#include <map>
#include <sstream>
#include <string>

namespace heft::testing {

inline std::map<std::string, std::string> ParseKeyValues(const std::string& line) {
  std::map<std::string, std::string> kv;
  std::istringstream words(line);
  std::string word;
  while (words >> word) {
    const auto eq = word.find('=');
    if (eq != std::string::npos) kv[word.substr(0, eq)] = word.substr(eq + 1);
  }
  return kv;
}

}  // namespace heft::testing
