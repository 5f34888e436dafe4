// The Bus a service process talks on (services/*/main.cc). Kept apart from
// the services' logic, which only sees transport::Bus, so unit tests run it
// over the in-memory bus.
#pragma once

#include <memory>
#include <string>

#include "heft/cluster.pb.h"
#include "heft/transport/bus.h"

namespace heft::cluster {

// Cyclone DDS on config.dds().domain_id(). dds.config_file (relative to
// `config_path`) is handed to Cyclone as CYCLONEDDS_URI unless the
// environment already sets one. Throws heft::Error naming the config and
// field if that file does not exist, if heft was built without DDS, or if
// the middleware fails to start.
std::unique_ptr<transport::Bus> MakeServiceBus(const ClusterConfig& config, const std::string& config_path);

// The data-plane Bus (trajectory chunks only) on dds.data_domain_id
// (default domain_id + 1). Its own domain, because Cyclone stops delivering
// everything to a process while one of its keep-all readers is full: the
// learner's full trajectory queue (the workers' back-pressure) must not
// hold up parameter uploads, fetches or heartbeats.
std::unique_ptr<transport::Bus> MakeServiceDataBus(const ClusterConfig& config, const std::string& config_path);
int DataDomain(const ClusterConfig& config);

}  // namespace heft::cluster
