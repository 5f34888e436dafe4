# Messaging middleware adapters. Cyclone DDS stays inside this module: its
# headers appear only in this folder's .cc files and it is a PRIVATE link dep.

# The IDL type, generated to C by idlc. idlc_generate makes an INTERFACE
# target whose sources would be compiled into every target linking it, so it
# is compiled once here, without heft's warning flags (generated code).
idlc_generate(TARGET heft_transport_idl FILES keyed_blob.idl)
add_library(heft_transport_idl_c STATIC)
target_link_libraries(heft_transport_idl_c PRIVATE heft_transport_idl)
target_link_libraries(heft_transport_idl_c PUBLIC CycloneDDS::ddsc)
target_include_directories(heft_transport_idl_c PUBLIC ${CMAKE_CURRENT_BINARY_DIR})

heft_module(NAME transport
  SOURCES memory_bus.cc dds_config.cc dds_bus.cc dds_benchmark.cc health_file.cc
  PUBLIC_DEPS heft::common
  PRIVATE_DEPS heft_transport_idl_c CycloneDDS::ddsc Threads::Threads)

# The LCM adapter (teleop middleware): liblcm is PRIVATE, so only
# lcm_endpoint.cc includes <lcm/lcm-cpp.hpp>; the generated heft_lcm message
# structs (lcm/) are PUBLIC and header-only. A separate target so the teleop
# side does not link Cyclone DDS.
heft_module(NAME transport_lcm
  SOURCES lcm_messages.cc lcm_endpoint.cc
  PUBLIC_DEPS heft::common heft::lcm_types
  PRIVATE_DEPS lcm::lcm)

# A Unitree humanoid's low-level DDS interface (rt/lowcmd, rt/lowstate) with
# Unitree's own IDL types, for heft::robot_io's G1 bridge and `heft robot sim
# --interface unitree`. unitree_messages.h (structs and Unitree's CRC) and
# unitree_dds.h are Cyclone-free.
idlc_generate(TARGET heft_unitree_idl FILES unitree_hg.idl)
add_library(heft_unitree_idl_c STATIC)
target_link_libraries(heft_unitree_idl_c PRIVATE heft_unitree_idl)
target_link_libraries(heft_unitree_idl_c PUBLIC CycloneDDS::ddsc)
target_include_directories(heft_unitree_idl_c PUBLIC ${CMAKE_CURRENT_BINARY_DIR})

heft_module(NAME transport_unitree
  SOURCES unitree_messages.cc unitree_dds.cc
  PUBLIC_DEPS heft::common
  PRIVATE_DEPS heft::transport heft_unitree_idl_c CycloneDDS::ddsc)
