heft_module(NAME common
  SOURCES error.cc text_proto.cc thread_pool.cc logging.cc paths.cc checksum.cc svg.cc netns.cc mount_namespace.cc
  PUBLIC_DEPS protobuf::libprotobuf spdlog::spdlog fmt::fmt Eigen3::Eigen Threads::Threads
  PRIVATE_DEPS ZLIB::ZLIB)
target_compile_definitions(heft_common PRIVATE HEFT_DEFAULT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
