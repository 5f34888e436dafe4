// An in-memory Bus with the semantics of bus.h (reliable keep-all with
// back-pressure, keep-last per key, transient-local late joiners), for
// unit tests of the logic above the transport. All writers and readers of
// one MemoryBus object (and its copies via shared_ptr) see each other.
// Thread-safe. Never used by an integration test or a service.
#pragma once

#include <memory>

#include "heft/transport/bus.h"

namespace heft::transport {

std::shared_ptr<Bus> MakeMemoryBus();

}  // namespace heft::transport
