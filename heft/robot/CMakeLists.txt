heft_module(NAME robot
  SOURCES robot_model.cc robot_state.cc geometry.cc mjcf_import.cc
  PUBLIC_DEPS heft::common heft::proto mujoco::mujoco
  PRIVATE_DEPS LibXml2::LibXml2)
