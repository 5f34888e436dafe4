# The deployable runtime (checkpoint files + the Eigen batch-1 student and
# adapter) is its own torch-free target, so a robot binary links no libtorch.
heft_module(NAME rl_deploy
  SOURCES checkpoint.cc deployable_policy.cc
  PUBLIC_DEPS heft::common heft::proto Eigen3::Eigen)

# Training: torch stays private to heft_rl (its public headers are torch-free).
heft_module(NAME rl
  SOURCES gae.cc tensorboard_writer.cc rma_learner.cc trainer.cc learner_benchmark.cc
  PUBLIC_DEPS heft::rl_deploy heft::sim heft::common heft::proto
  PRIVATE_DEPS ${TORCH_LIBRARIES})
