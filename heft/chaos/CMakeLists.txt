# Chaos soaks (`heft chaos`): the real service binaries under a seeded
# fault schedule, their invariants checked throughout. Above the services'
# modules; nothing below depends on it.
heft_module(NAME chaos
  SOURCES fault_schedule.cc labeler_chaos.cc
  PUBLIC_DEPS heft::labeler heft::labeler_store heft::cluster_params heft::wpc heft::motion heft::common heft::proto)
