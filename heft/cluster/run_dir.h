// Paths of a ClusterConfig (proto/heft/cluster.proto) shared by the services.
#pragma once

#include <string>

#include "heft/cluster.pb.h"

namespace heft::cluster {

// The run directory: run_dir relative to the cluster config at
// `config_path`, else the train config's run_dir (relative to the train
// config). Reads only the train config's text, no env or robot files.
// Throws heft::Error naming the file and field if neither is set or the
// train config cannot be read.
std::string ResolveRunDir(const ClusterConfig& config, const std::string& config_path);

}  // namespace heft::cluster
