# Third-party packages, all from Debian 12 (see scripts/setup).
find_package(Threads REQUIRED)
find_package(Protobuf REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(fmt REQUIRED)
find_package(GTest REQUIRED)
find_package(CLI11 CONFIG QUIET)

# Cyclone DDS 0.10 (C API; cyclonedds-dev + cyclonedds-tools for idlc).
# Only heft/transport links it.
find_package(CycloneDDS REQUIRED)

find_package(mujoco REQUIRED)
# Debian bug: mujoco's exported INTERFACE_INCLUDE_DIRECTORIES names
# /usr/include/libqhull_r/, which only exists with libqhull-dev; drop
# entries that do not exist so the generate step never fails.
get_target_property(_mj_includes mujoco::mujoco INTERFACE_INCLUDE_DIRECTORIES)
set(_mj_kept "")
foreach(_dir IN LISTS _mj_includes)
  if(EXISTS "${_dir}")
    list(APPEND _mj_kept "${_dir}")
  endif()
endforeach()
set_target_properties(mujoco::mujoco PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_mj_kept}")

# libxml2: heft robot import rewrites MuJoCo 3.x MJCF (heft/robot only).
find_package(LibXml2 REQUIRED)
# yaml-cpp: a peer policy's deploy.yaml (heft/eval/peer_policy only).
find_package(yaml-cpp REQUIRED)

find_package(zstd REQUIRED)
find_package(ZLIB REQUIRED)
# Debian's libzip CMake package also imports the zipcmp/zipmerge tools,
# which live in another package, and fails without them: find the library
# directly instead.
find_path(LIBZIP_INCLUDE_DIR zip.h REQUIRED)
find_library(LIBZIP_LIBRARY zip REQUIRED)
add_library(heft_libzip INTERFACE)
target_include_directories(heft_libzip INTERFACE ${LIBZIP_INCLUDE_DIR})
target_link_libraries(heft_libzip INTERFACE ${LIBZIP_LIBRARY})
add_library(libzip::zip ALIAS heft_libzip)

# libtorch (CPU). Only heft_rl's torch translation units include it.
find_package(Torch REQUIRED)

# SQLite 3 (libsqlite3-dev): the labeler coordinator's job store. Only
# heft/labeler links it.
find_package(SQLite3 REQUIRED)

# LCM 1.3.1 (liblcm-dev, liblcm-bin): no CMake config, and lcm.pc needs the
# glib dev files, so find the pieces directly. Only heft/transport's LCM
# adapter links liblcm; the generated message headers (lcm/) need only
# <lcm/lcm_coretypes.h>.
find_path(LCM_INCLUDE_DIR lcm/lcm-cpp.hpp REQUIRED)
find_library(LCM_LIBRARY lcm REQUIRED)
find_program(LCM_GEN_EXECUTABLE lcm-gen REQUIRED)
add_library(heft_liblcm INTERFACE)
target_include_directories(heft_liblcm SYSTEM INTERFACE ${LCM_INCLUDE_DIR})
target_link_libraries(heft_liblcm INTERFACE ${LCM_LIBRARY})
add_library(lcm::lcm ALIAS heft_liblcm)
