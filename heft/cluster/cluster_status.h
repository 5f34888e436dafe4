// `heft cluster status`: the latest heartbeat of every service on the bus.
#pragma once

#include <string>
#include <vector>

#include "heft/cluster.pb.h"
#include "heft/transport/bus.h"

namespace heft::cluster {

// Reads the status topic for `wait_s` (transient-local: each live service's
// last beat arrives at once) and returns the newest beat per service id.
std::vector<Heartbeat> CollectHeartbeats(transport::Bus& bus, double wait_s);

// A table: service, role, state, version, lag, frames/s, chunks, last beat.
// Worker lag = the learner's version minus the worker's.
std::string FormatStatusTable(const std::vector<Heartbeat>& beats, double now_wall_time);

}  // namespace heft::cluster
