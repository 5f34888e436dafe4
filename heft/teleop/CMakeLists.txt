# Teleop deployment. vr_trackers: the VR tracker names and the robot body
# each sits on, shared by both modules below. teleop_sim: the robot-side stand-ins the gateway talks
# to over LCM (`heft robot sim`, `heft vr replay`); lcm-cpp.hpp only in .cc
# files.
heft_module(NAME vr_trackers
  SOURCES vr_trackers.cc
  PUBLIC_DEPS heft::robot)

heft_module(NAME teleop_sim
  SOURCES sim_robot.cc vr_stream.cc
  PUBLIC_DEPS heft::vr_trackers heft::transport_lcm heft::transport_unitree heft::motion heft::robot
  PRIVATE_DEPS lcm::lcm)

# The gateway's logic (modes, safety, retargeting, the student's
# observation); I/O-free, so tests drive it with synthetic messages.
heft_module(NAME teleop
  SOURCES gateway.cc gateway_service.cc
  PUBLIC_DEPS heft::vr_trackers heft::transport_lcm heft::sim heft::motion heft::robot heft::proto
  PRIVATE_DEPS heft::peer_observation heft::rl_deploy lcm::lcm)
