# The deployable runtime (checkpoint files + the Eigen batch-1 student and
# adapter) is its own torch-free target, so a robot binary links no libtorch.
heft_module(NAME rl_deploy
  SOURCES checkpoint.cc deployable_policy.cc gemv.cc onnx_policy.cc shipped_manifest.cc
  PUBLIC_DEPS heft::common heft::proto Eigen3::Eigen)
# The student's matrix-vector products are the gateway's main cost per tick.
# gemv.cc carries AVX2 and AVX-512 kernels in every build and picks one at
# run time; a build for one robot PC may also compile the rest (and the
# baseline kernel) for its CPU, e.g. -DHEFT_DEPLOY_MARCH=native or x86-64-v3;
# the default stays portable (baseline x86-64), like every other target.
set(HEFT_DEPLOY_MARCH "" CACHE STRING "-march for the deployable policy's inference (empty: portable)")
if(HEFT_DEPLOY_MARCH)
  set_source_files_properties(deployable_policy.cc gemv.cc PROPERTIES COMPILE_OPTIONS "-march=${HEFT_DEPLOY_MARCH};-O3"
    COMPILE_DEFINITIONS "HEFT_DEPLOY_MARCH_NAME=\"${HEFT_DEPLOY_MARCH}\"")
endif()

# Whether a checkpoint fits a robot and env (CheckCheckpointMatches):
# torch-free, for the WPC expert and the other checkpoint readers.
heft_module(NAME checkpoint_match
  SOURCES checkpoint_match.cc
  PUBLIC_DEPS heft::sim heft::robot heft::common heft::proto)

# Training: torch stays private to heft_rl (its public headers are torch-free).
heft_module(NAME rl
  SOURCES blas_threads.cc gae.cc tensorboard_writer.cc rma_learner.cc rollout_buffer.cc trainer.cc learner_benchmark.cc
  PUBLIC_DEPS heft::rl_deploy heft::checkpoint_match heft::sim heft::common heft::proto
  PRIVATE_DEPS ${TORCH_LIBRARIES} ${CMAKE_DL_LIBS})
