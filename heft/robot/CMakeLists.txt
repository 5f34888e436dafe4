heft_module(NAME robot
  SOURCES robot_model.cc robot_state.cc geometry.cc
  PUBLIC_DEPS heft::common heft::proto mujoco::mujoco)
