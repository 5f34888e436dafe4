# The `heft` command-line tool: thin wiring of the core modules.
add_executable(heft main.cc sim_commands.cc bench_sim.cc bench_solver.cc motion_commands.cc bench_motion.cc bench_reconstruct.cc train_commands.cc bench_learn.cc
  cluster_commands.cc bench_labeler.cc eval_commands.cc teleop_commands.cc bench_teleop.cc bench_teleop_soak.cc view_commands.cc chaos_commands.cc)
target_compile_options(heft PRIVATE ${HEFT_WARNINGS})
target_link_libraries(heft PRIVATE heft::chaos heft::view heft::teleop heft::teleop_sim heft::cluster heft::labeler heft::eval heft::wpc heft::rl heft::sim heft::motion)
