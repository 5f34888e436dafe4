# Bridges from heft's LCM robot interface to robots' own interfaces. g1_bridge:
# a Unitree G1's DDS low-level interface (heft::transport_unitree); the
# logic (g1_bridge.cc) is I/O-free, the loop (g1_bridge_service.cc) owns LCM
# and DDS.
heft_module(NAME robot_io
  SOURCES g1_bridge.cc g1_bridge_service.cc
  PUBLIC_DEPS heft::transport_unitree heft::transport_lcm heft::robot heft::proto
  PRIVATE_DEPS lcm::lcm)
