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

# service_bus.cc takes the DDS bus up through __has_include. Neither ninja's
# depfile nor ccache's direct mode notice a header that appears later, so the
# glob re-runs CMake when it does and the definition changes the compile
# command: the object built without DDS is not reused.
file(GLOB HEFT_DDS_BUS_HEADER CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/heft/transport/dds_bus.h")
if(HEFT_DDS_BUS_HEADER)
  set_source_files_properties(service_bus.cc PROPERTIES COMPILE_DEFINITIONS HEFT_DDS_BUS_HEADER=1)
endif()
