# param_server: stores and serves parameter versions. Links no libtorch.
add_executable(param_server main.cc)
target_compile_options(param_server PRIVATE ${HEFT_WARNINGS})
target_link_libraries(param_server PRIVATE heft::cluster_params)
