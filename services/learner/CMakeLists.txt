add_executable(learner main.cc)
target_compile_options(learner PRIVATE ${HEFT_WARNINGS})
target_link_libraries(learner PRIVATE heft::cluster)
