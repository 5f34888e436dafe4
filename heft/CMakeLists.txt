# Core library: one module per folder, one-way dependencies top to bottom.
add_subdirectory(common)
add_subdirectory(robot)
add_subdirectory(motion)
add_subdirectory(sim)
add_subdirectory(rl)
add_subdirectory(wpc)
add_subdirectory(transport)
add_subdirectory(cluster)
