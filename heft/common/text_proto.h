// Loading protobuf text-format configs with errors that name the file, the
// line and column, and the offending field or value.
#pragma once

#include <string>

#include <google/protobuf/message.h>

namespace heft {

// Parses `text` (from `source_name`, used in messages) into `message`,
// replacing its contents. Unknown fields and malformed values are errors.
// Throws heft::Error "FILE:LINE:COL: <parser message>".
void ParseTextProto(const std::string& text, const std::string& source_name,
                    google::protobuf::Message* message);

// Reads and parses a text-format file. Throws heft::Error if the file cannot
// be read or does not parse.
void LoadTextProtoFile(const std::string& path, google::protobuf::Message* message);

// Typed convenience wrapper around LoadTextProtoFile.
template <typename M>
M LoadTextProto(const std::string& path) {
  M message;
  LoadTextProtoFile(path, &message);
  return message;
}

// Applies "field.path=value" overrides (text-format values) on top of a
// message, e.g. "num_envs=8", "reward.survival.weight=2" or
// "observation.student_reference_steps=[0,1,2]" (a repeated field is
// replaced as a whole). Throws
// heft::Error naming the override on an unknown field or bad value.
void ApplyTextProtoOverride(const std::string& assignment, google::protobuf::Message* message);

// The message in text format (for writing generated configs).
std::string TextProtoString(const google::protobuf::Message& message);

// Reads a whole file. Throws heft::Error naming the path if it cannot.
std::string ReadFileOrThrow(const std::string& path);

}  // namespace heft
