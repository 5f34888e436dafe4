# heft's LCM message types (package heft_lcm), generated to C++ by lcm-gen
# into the build tree. The generated headers include only
# <lcm/lcm_coretypes.h> (inline encode/decode, no liblcm symbols), so any
# module may use the message structs; lcm::LCM itself stays inside
# heft/transport's LCM adapter. The same .lcm files work with lcm-spy and
# lcm-logger (lcm-gen -j for the Java jar lcm-spy loads).
set(HEFT_LCM_TYPES vr_frame_t robot_state_t robot_command_t gateway_status_t mode_request_t sim_truth_t)
set(_gen_dir ${CMAKE_CURRENT_BINARY_DIR}/gen)
set(_headers "")
set(_sources "")
foreach(_t IN LISTS HEFT_LCM_TYPES)
  list(APPEND _sources ${CMAKE_CURRENT_SOURCE_DIR}/${_t}.lcm)
  list(APPEND _headers ${_gen_dir}/heft_lcm/${_t}.hpp)
endforeach()
add_custom_command(
  OUTPUT ${_headers}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${_gen_dir}
  COMMAND ${LCM_GEN_EXECUTABLE} -x --cpp-std c++11 --cpp-hpath ${_gen_dir} ${_sources}
  DEPENDS ${_sources}
  COMMENT "lcm-gen: heft_lcm types"
  VERBATIM)
add_custom_target(heft_lcm_gen DEPENDS ${_headers})

# Header-only: the generated structs. SYSTEM keeps heft's warnings off them.
add_library(heft_lcm_types INTERFACE)
add_library(heft::lcm_types ALIAS heft_lcm_types)
add_dependencies(heft_lcm_types heft_lcm_gen)
target_include_directories(heft_lcm_types SYSTEM INTERFACE ${_gen_dir} ${LCM_INCLUDE_DIR})

# Java classes of the same types in build/lcm/heft_lcm_types.jar, so lcm-spy
# can decode them: CLASSPATH=build/lcm/heft_lcm_types.jar lcm-spy. Built
# when a JDK and LCM's lcm.jar (liblcm-java) are present.
find_program(HEFT_JAVAC javac)
find_program(HEFT_JAR jar)
find_file(HEFT_LCM_JAR lcm.jar PATHS /usr/share/java NO_DEFAULT_PATH)
if(HEFT_JAVAC AND HEFT_JAR AND HEFT_LCM_JAR)
  set(_java_dir ${CMAKE_CURRENT_BINARY_DIR}/java)
  set(_jar ${CMAKE_CURRENT_BINARY_DIR}/heft_lcm_types.jar)
  add_custom_command(
    OUTPUT ${_jar}
    COMMAND ${CMAKE_COMMAND} -E rm -rf ${_java_dir}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${_java_dir}/classes
    COMMAND ${LCM_GEN_EXECUTABLE} -j --jpath ${_java_dir}/src ${_sources}
    COMMAND sh -c "${HEFT_JAVAC} -nowarn -cp ${HEFT_LCM_JAR} -d ${_java_dir}/classes ${_java_dir}/src/heft_lcm/*.java"
    COMMAND ${HEFT_JAR} cf ${_jar} -C ${_java_dir}/classes .
    DEPENDS ${_sources}
    COMMENT "lcm-gen -j: heft_lcm_types.jar for lcm-spy"
    VERBATIM)
  add_custom_target(heft_lcm_java ALL DEPENDS ${_jar})
else()
  message(STATUS "heft: no JDK or lcm.jar (liblcm-java): heft_lcm_types.jar for lcm-spy is not built")
endif()
