add_executable(rollout_worker main.cc)
target_compile_options(rollout_worker PRIVATE ${HEFT_WARNINGS})
target_link_libraries(rollout_worker PRIVATE heft::cluster)
