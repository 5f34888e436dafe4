# g1_bridge: runs on the robot PC beside teleop_gateway. Links no libtorch.
add_executable(g1_bridge main.cc)
target_compile_options(g1_bridge PRIVATE ${HEFT_WARNINGS})
target_link_libraries(g1_bridge PRIVATE heft::robot_io)
