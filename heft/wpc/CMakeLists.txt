# WPC labels: Algorithm 1's window search, experts, caps files, cap traces.
# Torch reaches this module only through heft::rl (expert.cc); its headers
# stay torch-free.
heft_module(NAME wpc
  SOURCES window_search.cc expert.cc caps_file.cc trace_plot.cc
  PUBLIC_DEPS heft::sim heft::common heft::proto
  PRIVATE_DEPS heft::rl)
