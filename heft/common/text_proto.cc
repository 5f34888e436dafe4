#include "heft/common/text_proto.h"

#include <fstream>
#include <sstream>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include "heft/common/error.h"

namespace heft {
namespace {

// Collects the first parser error with its position.
class FirstErrorCollector : public google::protobuf::io::ErrorCollector {
 public:
  void AddError(int line, google::protobuf::io::ColumnNumber column,
                const std::string& message) override {
    if (!has_error_) {
      has_error_ = true;
      line_ = line + 1;
      column_ = column + 1;
      message_ = message;
    }
  }
  void AddWarning(int line, google::protobuf::io::ColumnNumber column,
                  const std::string& message) override {
    AddError(line, column, message);
  }
  bool has_error() const { return has_error_; }
  std::string Format(const std::string& source) const {
    return fmt::format("{}:{}:{}: {}", source, line_, column_, message_);
  }

 private:
  bool has_error_ = false;
  int line_ = 0;
  int column_ = 0;
  std::string message_;
};

}  // namespace

std::string TextProtoString(const google::protobuf::Message& message) {
  std::string text;
  google::protobuf::TextFormat::PrintToString(message, &text);
  return text;
}

std::string ReadFileOrThrow(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) ThrowError("{}: cannot open file for reading", path);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

void ParseTextProto(const std::string& text, const std::string& source_name,
                    google::protobuf::Message* message) {
  google::protobuf::TextFormat::Parser parser;
  FirstErrorCollector errors;
  parser.RecordErrorsTo(&errors);
  parser.AllowUnknownField(false);
  parser.AllowUnknownExtension(false);
  message->Clear();
  if (!parser.ParseFromString(text, message) || errors.has_error()) {
    if (errors.has_error()) throw Error(errors.Format(source_name));
    ThrowError("{}: text-format parse failed for {}", source_name,
               message->GetDescriptor()->full_name());
  }
}

void LoadTextProtoFile(const std::string& path, google::protobuf::Message* message) {
  ParseTextProto(ReadFileOrThrow(path), path, message);
}

void ApplyTextProtoOverride(const std::string& assignment, google::protobuf::Message* message) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    ThrowError("override '{}': expected field.path=value", assignment);
  }
  const std::string path = assignment.substr(0, eq);
  const std::string value = assignment.substr(eq + 1);
  // Build nested text format "a { b { c: value } }" and merge it in.
  std::string text;
  std::string closing;
  size_t start = 0;
  while (true) {
    const auto dot = path.find('.', start);
    const std::string part = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (dot == std::string::npos) {
      text += part + ": " + value;
      break;
    }
    text += part + " { ";
    closing += " }";
    start = dot + 1;
  }
  text += closing;
  // A repeated leaf is replaced, not appended to: clear it first. Unknown
  // path parts are left for the parser to report.
  {
    google::protobuf::Message* node = message;
    size_t begin = 0;
    while (node != nullptr) {
      const auto dot = path.find('.', begin);
      const std::string part = path.substr(begin, dot == std::string::npos ? std::string::npos : dot - begin);
      const auto* field = node->GetDescriptor()->FindFieldByName(part);
      if (field == nullptr) break;
      if (dot == std::string::npos) {
        if (field->is_repeated()) node->GetReflection()->ClearField(node, field);
        break;
      }
      if (field->type() != google::protobuf::FieldDescriptor::TYPE_MESSAGE || field->is_repeated()) break;
      node = node->GetReflection()->MutableMessage(node, field);
      begin = dot + 1;
    }
  }
  google::protobuf::TextFormat::Parser parser;
  FirstErrorCollector errors;
  parser.RecordErrorsTo(&errors);
  parser.AllowUnknownField(false);
  // Merging keeps every other field.
  if (!parser.MergeFromString(text, message) || errors.has_error()) {
    ThrowError("override '{}': {}", assignment,
               errors.has_error() ? errors.Format("override") : "parse failed");
  }
}

}  // namespace heft
