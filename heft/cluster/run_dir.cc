#include "heft/cluster/run_dir.h"

#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/train.pb.h"

namespace heft::cluster {

std::string ResolveRunDir(const ClusterConfig& config, const std::string& config_path) {
  if (config.has_run_dir() && !config.run_dir().empty()) return ResolveRelativeTo(config_path, config.run_dir());
  // A train_overrides "run_dir=..." wins over the train config's own (as in
  // LoadClusterConfig), relative to the cluster config.
  for (int i = config.train_overrides_size() - 1; i >= 0; --i) {
    const std::string& o = config.train_overrides(i);
    if (o.rfind("run_dir=", 0) != 0) continue;
    config::TrainConfig t;
    try {
      ParseTextProto(o.substr(0, 7) + ": " + o.substr(8), config_path, &t);
    } catch (const Error& e) {
      ThrowError("{}: field train_overrides: {}", config_path, e.what());
    }
    return ResolveRelativeTo(config_path, t.run_dir());
  }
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
