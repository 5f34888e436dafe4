heft_module(NAME sim
  SOURCES env_config.cc observation_layout.cc rewards.cc payload.cc randomization.cc
          tracking_env.cc vector_env.cc clip_sampler.cc actor_observation.cc
  PUBLIC_DEPS heft::motion heft::robot heft::common heft::proto)
