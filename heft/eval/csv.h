// The few CSV helpers heft/eval's readers share (eval.csv, recorded
// rollouts): plain comma-separated fields, no quoting (heft writes no
// commas inside fields).
#pragma once

#include <string>
#include <vector>

namespace heft::eval_csv {

// The fields of one line.
std::vector<std::string> SplitFields(const std::string& line);

// Field `index` (0-based) of line `line_number` of `source` as a finite
// number. Throws heft::Error naming the file, line, field and text.
double Number(const std::vector<std::string>& fields, int index, const std::string& source, int line_number);

}  // namespace heft::eval_csv
