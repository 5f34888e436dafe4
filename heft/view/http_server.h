// A small HTTP/1.0-style server for `heft view`: GET only, one thread per
// connection, Connection: close. It binds 127.0.0.1 and nothing else.
#pragma once

#include <atomic>
#include <functional>
#include <map>
#include <memory>
#include <string>

namespace heft {

struct HttpResponse {
  int status = 200;
  std::string content_type = "text/plain; charset=utf-8";
  std::string body;
};

class LocalHttpServer {
 public:
  // Answers GET `path` (without the query string); nullopt-like: a handler
  // returning status 404 means no such page.
  using Handler = std::function<HttpResponse(const std::string& path, const std::string& query)>;

  // Binds 127.0.0.1:`port` (0 = a free port the kernel picks) and starts
  // serving in the background. Throws heft::Error naming the port if it
  // cannot bind or listen.
  LocalHttpServer(int port, Handler handler);
  // Stops accepting, waits for connections in flight.
  ~LocalHttpServer();
  LocalHttpServer(const LocalHttpServer&) = delete;
  LocalHttpServer& operator=(const LocalHttpServer&) = delete;

  // The port bound (the kernel's pick when constructed with 0).
  int port() const { return port_; }
  // Requests answered so far (any status).
  long requests() const { return requests_.load(); }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
  std::atomic<long> requests_{0};
};

}  // namespace heft
