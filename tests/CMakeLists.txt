# Unit and integration tests, mirroring heft/.
heft_test(NAME common_tests SOURCES common/text_proto_test.cc common/thread_pool_test.cc common/rng_test.cc
  DEPS heft::common heft::proto)
heft_test(NAME robot_tests SOURCES robot/robot_model_test.cc robot/standing_test.cc robot/mjcf_import_test.cc
  DEPS heft::motion heft::robot)
heft_test(NAME motion_tests SOURCES motion/bvh_test.cc motion/retarget_test.cc motion/npz_test.cc
  motion/csv_import_test.cc motion/gmr_pickle_test.cc motion/vr_reconstruction_test.cc motion/procedural_test.cc motion/splits_test.cc
  motion/motion_library_test.cc DEPS heft::motion)
heft_test(NAME sim_tests SOURCES sim/observation_test.cc sim/rewards_test.cc sim/payload_test.cc
  sim/vector_env_test.cc sim/env_config_test.cc DEPS heft::sim)
# Own binary: it replaces the global operator new to count allocations.
heft_test(NAME sim_allocation_tests SOURCES sim/no_allocation_test.cc DEPS heft::sim)
# GCC flags free() inside a replaced operator delete as a mismatch; it is not.
target_compile_options(sim_allocation_tests PRIVATE -Wno-mismatched-new-delete)
# Torch tests share one process each (libtorch costs ~1 s to load).
heft_test(NAME rl_tests SOURCES rl/ppo_math_test.cc rl/checkpoint_test.cc rl/tensorboard_test.cc rl/blas_threads_test.cc
  rl/deployable_test.cc rl/gemv_test.cc rl/onnx_policy_test.cc rl/train_config_test.cc rl/segment_test.cc DEPS heft::rl)
heft_test(NAME rl_learning_tests SOURCES rl/cartpole_learning_test.cc DEPS heft::rl TIMEOUT 900)
# The distributed actor-learner's logic over the in-memory bus.
heft_test(NAME cluster_tests SOURCES cluster/cluster_logic_test.cc DEPS heft::cluster)
# The services as processes over Cyclone DDS (loopback, and three network
# namespaces); they run the binaries in build/bin.
heft_test(NAME cluster_integration_tests SOURCES cluster/cluster_integration_test.cc cluster/cluster_netns_test.cc
  DEPS heft::cluster heft::transport TIMEOUT 1200)
add_dependencies(cluster_integration_tests param_server learner rollout_worker heft)
# The parameter store, server and client over the in-memory bus, and the
# server over DDS against a SIGSTOPped requester process (this binary
# again); torch-free.
heft_test(NAME cluster_param_tests SOURCES cluster/param_store_test.cc cluster/param_server_test.cc
  cluster/param_server_process_test.cc DEPS heft::cluster_params heft::transport)
# Memory and DDS buses. DDS tests pin Cyclone to lo and start peer processes
# of this same binary (dds_process_test.cc).
heft_test(NAME transport_tests SOURCES transport/bus_test.cc transport/dds_bus_test.cc
  transport/dds_config_test.cc transport/dds_process_test.cc transport/dds_benchmark_test.cc
  transport/health_file_test.cc
  DEPS heft::transport TIMEOUT 300)
# The labeler coordinator's job store; the tests also open the database
# directly to plant foreign, newer-schema and corrupt files.
heft_test(NAME labeler_store_tests SOURCES labeler/job_store_test.cc DEPS heft::labeler_store SQLite::SQLite3)
# WPC: load grids, window split, Algorithm 1 with built-in experts, the
# checkpoint expert, caps files, cap trace plots.
heft_test(NAME wpc_tests SOURCES wpc/window_search_test.cc wpc/caps_file_test.cc wpc/expert_test.cc
  wpc/trace_plot_test.cc DEPS heft::wpc heft::rl)
# Evaluation: metrics on synthetic rollouts, the rollout runner and a small
# payload sweep in the G1 simulator, reports and bad input.
heft_test(NAME eval_tests SOURCES eval/metrics_test.cc eval/rollout_test.cc eval/report_test.cc
  eval/ablation_configs_test.cc eval/quantized_student_test.cc eval/validation_test.cc eval/onnx_eval_test.cc
  DEPS heft::eval heft::rl heft::wpc heft::motion)
# The labeler farm as processes over DDS (coordinator, workers, CLI).
heft_test(NAME labeler_farm_tests SOURCES labeler/farm_integration_test.cc
  DEPS heft::labeler heft::wpc heft::cluster_params heft::motion TIMEOUT 900)
add_dependencies(labeler_farm_tests labeler heft)
# Unitree's CRC and messages, the G1 bridge's logic on a synthetic clock,
# and the Unitree DDS endpoint over loopback.
heft_test(NAME robot_io_tests SOURCES robot_io/g1_bridge_test.cc DEPS heft::robot_io heft::transport_unitree
  TIMEOUT 120)

# The G1 chain as processes (VR replay, gateway, g1_bridge, robot sim over
# Unitree DDS) in the binary's own network namespace.
heft_test(NAME g1_bridge_netns_tests SOURCES robot_io/g1_bridge_netns_test.cc
  DEPS heft::robot_io heft::transport_unitree heft::cluster_params heft::motion TIMEOUT 300)
add_dependencies(g1_bridge_netns_tests heft teleop_gateway g1_bridge)
set_tests_properties(g1_bridge_netns_tests PROPERTIES RUN_SERIAL TRUE)

# The LCM adapter and heft_lcm messages over memq:// (no network).
heft_test(NAME transport_lcm_tests SOURCES transport/lcm_test.cc DEPS heft::transport_lcm TIMEOUT 120)
# Teleop stand-ins: clip VR frames and log replay over memq:// (no network).
heft_test(NAME teleop_tests SOURCES teleop/vr_stream_test.cc teleop/gateway_test.cc teleop/gateway_observation_test.cc
  DEPS heft::teleop heft::teleop_sim lcm::lcm TIMEOUT 120)
# `heft robot sim` and `heft vr replay` as processes over LCM UDP multicast,
# in the test binary's own network namespace (it re-execs under unshare -n).
heft_test(NAME teleop_netns_tests SOURCES teleop/teleop_netns_test.cc
  DEPS heft::teleop heft::teleop_sim heft::cluster_params heft::motion heft::eval TIMEOUT 300)
add_dependencies(teleop_netns_tests heft teleop_gateway)
# Real-time processes (500 Hz sim, 50 Hz gateway): run alone, not beside
# another test's load on the two cores.
set_tests_properties(teleop_netns_tests PROPERTIES RUN_SERIAL TRUE)
# The viewer: geoms and FK poses as JSON, scenes from libraries, .npz clips
# and recorded eval runs, caps, the loopback HTTP server.
heft_test(NAME view_tests SOURCES view/scene_test.cc
  DEPS heft::view heft::eval heft::wpc heft::motion)
# `heft view` in headless Debian chromium on 127.0.0.1 (skips without
# /usr/bin/chromium): the page plays a generated clip; the screenshot shows
# the robot.
heft_test(NAME view_browser_tests SOURCES view/viewer_browser_test.cc
  DEPS heft::cluster_params heft::motion ZLIB::ZLIB TIMEOUT 300)
add_dependencies(view_browser_tests heft)

# deploy/compose/docker-compose.yml, statically and through podman-compose's
# parser (seconds; skipped, exit 77, where podman-compose is missing). The
# end-to-end deploy/compose/smoke takes minutes and needs root: not in ctest.
add_test(NAME compose_config COMMAND ${PROJECT_SOURCE_DIR}/deploy/compose/check-config)
set_tests_properties(compose_config PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 60 LABELS deploy)

# scripts/reference-run's lock and bad-input refusals (seconds; no training).
add_test(NAME reference_run_script COMMAND ${PROJECT_SOURCE_DIR}/tests/scripts/reference_run_test.sh)
set_tests_properties(reference_run_script PROPERTIES TIMEOUT 120 LABELS scripts)

# `heft chaos`: the fault schedule, the invariant check, and 2-minute soaks
# of the real labeler farm and cluster (serial: they load both cores).
heft_test(NAME chaos_tests SOURCES chaos/labeler_chaos_test.cc chaos/log_counter_test.cc DEPS heft::chaos TIMEOUT 1500)
add_dependencies(chaos_tests labeler param_server learner rollout_worker)
set_tests_properties(chaos_tests PROPERTIES RUN_SERIAL TRUE)
