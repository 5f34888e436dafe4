#include "heft/cluster/service_bus.h"

#include <cstdlib>
#include <filesystem>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/paths.h"

#include "heft/transport/dds_bus.h"
#include "heft/transport/health_file.h"

namespace heft::cluster {

namespace {

std::unique_ptr<transport::Bus> MakeBusOnDomain(const ClusterConfig& config, const std::string& config_path,
                                                int domain, const char* field) {
  if (domain < 0 || domain > 232) ThrowError("{}: field {}: {}: must be in [0, 232]", config_path, field, domain);
  if (config.dds().has_config_file() && !config.dds().config_file().empty()) {
    const std::string xml = ResolveRelativeTo(config_path, config.dds().config_file());
    if (!std::filesystem::is_regular_file(xml)) {
      ThrowError("{}: field dds.config_file: {}: no such file", config_path, xml);
    }
    // An explicit CYCLONEDDS_URI (a person debugging, a test harness) wins over the config.
    if (std::getenv("CYCLONEDDS_URI") == nullptr) {
      ::setenv("CYCLONEDDS_URI", ("file://" + std::filesystem::absolute(xml).string()).c_str(), 0);
    }
  }
  // HEFT_HEALTH_FILE (compose health checks): touched on every heartbeat.
  return transport::WithHealthFileFromEnv(transport::MakeDdsBus(domain));
}

}  // namespace

int DataDomain(const ClusterConfig& config) {
  return config.dds().data_domain_id() >= 0 ? config.dds().data_domain_id() : config.dds().domain_id() + 1;
}

std::unique_ptr<transport::Bus> MakeServiceBus(const ClusterConfig& config, const std::string& config_path) {
  return MakeBusOnDomain(config, config_path, config.dds().domain_id(), "dds.domain_id");
}

std::unique_ptr<transport::Bus> MakeServiceDataBus(const ClusterConfig& config, const std::string& config_path) {
  if (DataDomain(config) == config.dds().domain_id()) {
    ThrowError("{}: field dds.data_domain_id: {} equals dds.domain_id (trajectories need their own domain)", config_path,
               DataDomain(config));
  }
  return MakeBusOnDomain(config, config_path, DataDomain(config), "dds.data_domain_id");
}

}  // namespace heft::cluster
