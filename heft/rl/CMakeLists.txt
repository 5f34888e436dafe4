# Torch stays private to heft_rl: its public headers are torch-free.
heft_module(NAME rl
  SOURCES gae.cc tensorboard_writer.cc checkpoint.cc rma_learner.cc trainer.cc deployable_policy.cc evaluate.cc learner_benchmark.cc
  PUBLIC_DEPS heft::sim heft::common heft::proto
  PRIVATE_DEPS ${TORCH_LIBRARIES})
