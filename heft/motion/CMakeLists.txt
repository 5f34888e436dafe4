heft_module(NAME motion
  SOURCES clip.cc clip_kinematics.cc builtin_clips.cc motion_set.cc
  PUBLIC_DEPS heft::robot heft::common)
