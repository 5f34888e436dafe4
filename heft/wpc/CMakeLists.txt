# WPC labels: Algorithm 1's window search, experts, caps files, cap traces.
# Torch-free: a checkpoint expert runs through heft::rl_deploy (expert.cc),
# so the labeler links no libtorch.
heft_module(NAME wpc
  SOURCES window_search.cc expert.cc caps_file.cc trace_plot.cc
  PUBLIC_DEPS heft::sim heft::common heft::proto
  PRIVATE_DEPS heft::rl_deploy heft::checkpoint_match)
