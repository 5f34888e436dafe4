cmake_minimum_required(VERSION 3.22)
project(heft VERSION 0.1.0 LANGUAGES C CXX)

# C++17 everywhere, warnings on and clean.
set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE RelWithDebInfo)
endif()
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O2 -g1 -DNDEBUG")
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_C_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_LIBRARY_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)
set(CMAKE_ARCHIVE_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/lib)

# Warnings for heft's own targets only (generated code is compiled without -Werror).
set(HEFT_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wno-unused-parameter)
option(HEFT_WERROR "Treat warnings in heft's own code as errors" ON)
if(HEFT_WERROR)
  list(APPEND HEFT_WARNINGS -Werror)
endif()

include(cmake/dependencies.cmake)
include(cmake/heft_module.cmake)

enable_testing()

add_subdirectory(proto)
add_subdirectory(lcm)
add_subdirectory(heft)
add_subdirectory(apps)
add_subdirectory(services)
add_subdirectory(tests)
