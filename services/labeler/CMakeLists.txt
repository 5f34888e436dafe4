add_executable(labeler main.cc)
target_compile_options(labeler PRIVATE ${HEFT_WARNINGS})
target_link_libraries(labeler PRIVATE heft::labeler heft::wpc heft::motion)
