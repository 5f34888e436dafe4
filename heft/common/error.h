// Errors. Bad user input (files, configs, messages, CLI arguments) raises
// heft::Error whose message names the file, field and offending value;
// programmer invariants abort through HEFT_CHECK.
#pragma once

#include <stdexcept>
#include <string>

#include <fmt/format.h>

namespace heft {

// Bad input. The message is complete and user-facing.
class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

// Formats and throws heft::Error.
template <typename... Args>
[[noreturn]] void ThrowError(fmt::format_string<Args...> format, Args&&... args) {
  throw Error(fmt::format(format, std::forward<Args>(args)...));
}

namespace internal {
[[noreturn]] void CheckFailed(const char* condition, const char* file, int line,
                              const std::string& message);
template <typename... Args>
std::string FormatCheck(const char* format, Args&&... args) {
  return fmt::format(fmt::runtime(format), std::forward<Args>(args)...);
}
}  // namespace internal

}  // namespace heft

// Aborts with a message when an internal invariant is violated. Not for user
// input: use heft::ThrowError for that. Usage: HEFT_CHECK(cond) or
// HEFT_CHECK(cond, "format {}", value).
#define HEFT_CHECK(...) HEFT_CHECK_IMPL_(__VA_ARGS__, "")
#define HEFT_CHECK_IMPL_(condition, ...)                                         \
  do {                                                                           \
    if (!(condition)) {                                                          \
      ::heft::internal::CheckFailed(#condition, __FILE__, __LINE__,              \
                                    ::heft::internal::FormatCheck(__VA_ARGS__)); \
    }                                                                            \
  } while (0)
