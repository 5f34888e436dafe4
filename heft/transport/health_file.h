// A liveness file for container health checks: a Bus decorator that
// rewrites a file (its content: the wall time) whenever the process
// publishes a heartbeat on the status topic (topics.h, kStatusTopic), at
// most once a second. A health check then needs no DDS participant and no
// torch: "the file changed in the last N seconds" means the service's
// heartbeat loop is running (deploy/compose/docker-compose.yml checks its mtime).
//
//   auto bus = WithHealthFileFromEnv(MakeDdsBus(domain));  // HEFT_HEALTH_FILE=/tmp/heft-health
#pragma once

#include <memory>
#include <string>

#include "heft/transport/bus.h"

namespace heft::transport {

// `bus` with every status-topic writer touching `path` after each
// successful Write. Other topics pass through untouched. An empty path
// returns `bus` itself. Write errors on the file are ignored (a full disk
// makes the check fail, which is the point).
std::unique_ptr<Bus> WithHealthFile(std::unique_ptr<Bus> bus, const std::string& path);

// WithHealthFile(bus, $HEFT_HEALTH_FILE), or `bus` when the variable is
// unset or empty.
std::unique_ptr<Bus> WithHealthFileFromEnv(std::unique_ptr<Bus> bus);

}  // namespace heft::transport
