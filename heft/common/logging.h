// Named spdlog loggers, one per service or tool.
#pragma once

#include <memory>
#include <string>

#include <spdlog/spdlog.h>

namespace heft {

// Returns the logger `name`, creating a stderr logger on first use.
// Thread-safe.
std::shared_ptr<spdlog::logger> GetLogger(const std::string& name);

}  // namespace heft
