# The viewer (`heft view`): the robot's MJCF primitives and FK body poses as
# JSON, a loopback-only HTTP server (POSIX sockets) and the three.js page.
heft_module(NAME view
  SOURCES scene.cc http_server.cc viewer.cc viewer_page.cc
  PUBLIC_DEPS heft::motion heft::robot heft::common
  PRIVATE_DEPS heft::eval heft::wpc Threads::Threads)
