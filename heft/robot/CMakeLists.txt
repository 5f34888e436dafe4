heft_module(NAME robot
  SOURCES robot_model.cc robot_state.cc
  PUBLIC_DEPS heft::common heft::proto mujoco::mujoco)
