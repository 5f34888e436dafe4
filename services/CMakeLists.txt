# Thin service mains: parse the config, build the module objects, run.
add_subdirectory(param_server)
add_subdirectory(learner)
add_subdirectory(rollout_worker)
add_subdirectory(labeler)
add_subdirectory(teleop_gateway)
add_subdirectory(g1_bridge)
