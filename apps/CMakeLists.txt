add_subdirectory(heft)
