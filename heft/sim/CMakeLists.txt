heft_module(NAME sim
  SOURCES env_config.cc observation_layout.cc rewards.cc payload.cc randomization.cc
          tracking_env.cc vector_env.cc clip_sampler.cc actor_observation.cc
  PUBLIC_DEPS heft::motion heft::robot heft::common heft::proto)

# A peer's policy's deployment (deploy.yaml or ONNX metadata) and observation
# writer, shared by heft eval and the teleop gateway; yaml-cpp stays inside
# peer_observation.cc.
heft_module(NAME peer_observation
  SOURCES peer_observation.cc
  PUBLIC_DEPS heft::motion heft::robot heft::common heft::proto
  PRIVATE_DEPS yaml-cpp)
