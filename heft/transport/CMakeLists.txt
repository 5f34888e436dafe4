# Messaging middleware adapters. Cyclone DDS stays inside this module.
heft_module(NAME transport
  SOURCES memory_bus.cc
  PUBLIC_DEPS heft::common
  PRIVATE_DEPS Threads::Threads)
