# Generated protobuf code, compiled once into heft_proto.
add_library(heft_proto STATIC
  heft/robot.proto
  heft/env.proto
  heft/motion.proto
  heft/motion_library.proto
  heft/train.proto
  heft/tensorboard.proto
  heft/cluster.proto
  heft/labeler.proto
  heft/teleop.proto
  heft/shipped.proto
  heft/onnx.proto
)
add_library(heft::proto ALIAS heft_proto)
protobuf_generate(TARGET heft_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(heft_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(heft_proto PUBLIC protobuf::libprotobuf)
