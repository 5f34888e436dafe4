# The distributed actor-learner's logic (services/* are thin mains over it).
heft_module(NAME cluster
  SOURCES service_identity.cc
  PUBLIC_DEPS heft::rl heft::transport heft::common heft::proto)
