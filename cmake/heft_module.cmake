# heft_module(NAME name SOURCES ... PUBLIC_DEPS ... PRIVATE_DEPS ...)
# One static library per module under heft/, exported as heft::name.
function(heft_module)
  cmake_parse_arguments(M "" "NAME" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(heft_${M_NAME} STATIC ${M_SOURCES})
  add_library(heft::${M_NAME} ALIAS heft_${M_NAME})
  target_include_directories(heft_${M_NAME} PUBLIC ${PROJECT_SOURCE_DIR})
  target_compile_options(heft_${M_NAME} PRIVATE ${HEFT_WARNINGS})
  target_link_libraries(heft_${M_NAME} PUBLIC ${M_PUBLIC_DEPS} PRIVATE ${M_PRIVATE_DEPS})
endfunction()

# heft_test(NAME name SOURCES ... DEPS ... [LABELS ...])
# One gtest binary per suite group; registered as a single ctest entry so a
# binary's start-up cost is paid once.
function(heft_test)
  cmake_parse_arguments(T "" "NAME;TIMEOUT" "SOURCES;DEPS;LABELS" ${ARGN})
  add_executable(${T_NAME} ${T_SOURCES})
  target_compile_options(${T_NAME} PRIVATE ${HEFT_WARNINGS})
  target_link_libraries(${T_NAME} PRIVATE ${T_DEPS} GTest::gtest GTest::gtest_main)
  add_test(NAME ${T_NAME} COMMAND ${T_NAME} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  if(NOT T_TIMEOUT)
    set(T_TIMEOUT 600)
  endif()
  set_tests_properties(${T_NAME} PROPERTIES TIMEOUT ${T_TIMEOUT}
    ENVIRONMENT "HEFT_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  if(T_LABELS)
    set_tests_properties(${T_NAME} PROPERTIES LABELS "${T_LABELS}")
  endif()
endfunction()
