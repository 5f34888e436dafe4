#include "heft/eval/csv.h"

#include <cmath>
#include <cstdlib>

#include "heft/common/error.h"

namespace heft::eval_csv {

std::vector<std::string> SplitFields(const std::string& line) {
  std::vector<std::string> out;
  size_t begin = 0;
  while (true) {
    const size_t comma = line.find(',', begin);
    out.push_back(line.substr(begin, comma == std::string::npos ? std::string::npos : comma - begin));
    if (comma == std::string::npos) return out;
    begin = comma + 1;
  }
}

double Number(const std::vector<std::string>& f, int i, const std::string& source, int line_number) {
  char* end = nullptr;
  const double v = std::strtod(f[i].c_str(), &end);
  if (f[i].empty() || end != f[i].c_str() + f[i].size() || !std::isfinite(v)) {
    ThrowError("{}: line {}: field {} '{}': expected a number", source, line_number, i + 1, f[i]);
  }
  return v;
}

}  // namespace heft::eval_csv
