# The distributed actor-learner's logic (services/* are thin mains over it).

# The parameter store and server, their client, and the plumbing every
# service shares. Torch-free, so param_server starts without libtorch (~1 s).
heft_module(NAME cluster_params
  SOURCES service_identity.cc service_bus.cc run_dir.cc param_store.cc param_server.cc param_client.cc
    stop_signal.cc process.cc cluster_status.cc
  PUBLIC_DEPS heft::rl_deploy heft::transport heft::common heft::proto)

# The learner and rollout worker (torch, through heft::rl), the config
# loader they share, and the one-machine launcher.
heft_module(NAME cluster
  SOURCES cluster_config.cc trajectory_chunk.cc rollout_worker.cc learner_service.cc local_cluster.cc
  PUBLIC_DEPS heft::cluster_params heft::rl heft::transport heft::common heft::proto)

