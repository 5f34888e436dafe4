# Teleop deployment. teleop_sim: the robot-side stand-ins the gateway talks
# to over LCM (`heft robot sim`, `heft vr replay`); lcm-cpp.hpp only in .cc
# files.
heft_module(NAME teleop_sim
  SOURCES sim_robot.cc vr_stream.cc
  PUBLIC_DEPS heft::transport_lcm heft::motion heft::robot
  PRIVATE_DEPS lcm::lcm)
