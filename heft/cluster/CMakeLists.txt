# The distributed actor-learner's logic (services/* are thin mains over it).
heft_module(NAME cluster
  SOURCES service_identity.cc cluster_config.cc trajectory_chunk.cc rollout_worker.cc learner_service.cc
    stop_signal.cc process.cc local_cluster.cc cluster_status.cc
  PUBLIC_DEPS heft::rl heft::transport heft::common heft::proto)
