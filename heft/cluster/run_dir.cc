#include "heft/cluster/run_dir.h"

#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/train.pb.h"

namespace heft::cluster {

std::string ResolveRunDir(const ClusterConfig& config, const std::string& config_path) {
  if (config.has_run_dir() && !config.run_dir().empty()) return ResolveRelativeTo(config_path, config.run_dir());
  if (!config.has_train() || config.train().empty()) {
    ThrowError("{}: field run_dir: not set, and no train config (field train) to take it from", config_path);
  }
  const std::string train_path = ResolveRelativeTo(config_path, config.train());
  config::TrainConfig train;
  try {
    LoadTextProtoFile(train_path, &train);
  } catch (const Error& e) {
    ThrowError("{}: field train: {}", config_path, e.what());
  }
  if (!train.has_run_dir() || train.run_dir().empty()) {
    ThrowError("{}: field run_dir: not set, nor in the train config {}", config_path, train_path);
  }
  return ResolveRelativeTo(train_path, train.run_dir());
}

}  // namespace heft::cluster
