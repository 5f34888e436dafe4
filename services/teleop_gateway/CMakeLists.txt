# teleop_gateway: runs on the robot PC. Links no libtorch (the student runs
# on Eigen through heft::rl_deploy).
add_executable(teleop_gateway main.cc)
target_compile_options(teleop_gateway PRIVATE ${HEFT_WARNINGS})
target_link_libraries(teleop_gateway PRIVATE heft::teleop heft::transport_lcm)
