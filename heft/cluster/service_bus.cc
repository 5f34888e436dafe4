#include "heft/cluster/service_bus.h"

#include <cstdlib>
#include <filesystem>

#include "heft/common/error.h"
#include "heft/common/logging.h"
#include "heft/common/paths.h"

// The DDS adapter lands with the transport module's DDS work; until then a
// build without it still compiles and fails clearly at start.
#if __has_include("heft/transport/dds_bus.h")
#include "heft/transport/dds_bus.h"
#define HEFT_HAVE_DDS_BUS 1
#endif

namespace heft::cluster {

std::unique_ptr<transport::Bus> MakeServiceBus(const ClusterConfig& config, const std::string& config_path) {
  const int domain = config.dds().domain_id();
  if (domain < 0) ThrowError("{}: field dds.domain_id: {}: must be >= 0", config_path, domain);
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
#ifdef HEFT_HAVE_DDS_BUS
  return transport::MakeDdsBus(domain);
#else
  ThrowError("{}: this heft was built without DDS (heft/transport/dds_bus.h); cannot join domain {}", config_path,
             domain);
#endif
}

}  // namespace heft::cluster
