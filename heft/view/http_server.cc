#include "heft/view/http_server.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <thread>

#include <fmt/format.h>

#include "heft/common/error.h"

namespace heft {
namespace {

const char* StatusText(int status) {
  switch (status) {
    case 200: return "OK";
    case 400: return "Bad Request";
    case 404: return "Not Found";
    case 405: return "Method Not Allowed";
    default: return "Internal Server Error";
  }
}

void SendAll(int fd, const std::string& bytes) {
  size_t sent = 0;
  while (sent < bytes.size()) {
    const ssize_t n = ::send(fd, bytes.data() + sent, bytes.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) {
      if (n < 0 && errno == EINTR) continue;
      return;  // the browser went away
    }
    sent += static_cast<size_t>(n);
  }
}

}  // namespace

struct LocalHttpServer::Impl {
  int listen_fd = -1;
  std::atomic<bool> stop{false};
  std::thread acceptor;
  Handler handler;
  std::mutex mu;
  std::condition_variable idle;
  int in_flight = 0;  // guarded by mu
  LocalHttpServer* owner = nullptr;

  void Serve(int fd) {
    // Browsers open speculative connections that may never send: time out.
    timeval tv{5, 0};
    ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
    std::string request;
    char buf[4096];
    while (request.find("\r\n\r\n") == std::string::npos && request.size() < 65536) {
      const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
      if (n <= 0) break;
      request.append(buf, static_cast<size_t>(n));
    }
    if (request.find("\r\n") != std::string::npos) {
      HttpResponse r;
      const std::string line = request.substr(0, request.find("\r\n"));
      const size_t sp1 = line.find(' '), sp2 = line.rfind(' ');
      if (sp1 == std::string::npos || sp2 == sp1) {
        r = {400, "text/plain; charset=utf-8", "bad request line\n"};
      } else if (line.substr(0, sp1) != "GET") {
        r = {405, "text/plain; charset=utf-8", "GET only\n"};
      } else {
        const std::string target = line.substr(sp1 + 1, sp2 - sp1 - 1);
        const size_t q = target.find('?');
        const std::string path = target.substr(0, q);
        const std::string query = q == std::string::npos ? "" : target.substr(q + 1);
        try {
          r = handler(path, query);
        } catch (const std::exception& e) {
          r = {500, "text/plain; charset=utf-8", std::string(e.what()) + "\n"};
        }
      }
      SendAll(fd, fmt::format("HTTP/1.1 {} {}\r\nContent-Type: {}\r\nContent-Length: {}\r\nCache-Control: no-store\r\n"
                              "Connection: close\r\n\r\n",
                              r.status, StatusText(r.status), r.content_type, r.body.size()) +
                      r.body);
      owner->requests_.fetch_add(1);
    }
    ::shutdown(fd, SHUT_WR);
    ::close(fd);
  }

  void AcceptLoop() {
    while (!stop.load()) {
      pollfd p{listen_fd, POLLIN, 0};
      if (::poll(&p, 1, 100) <= 0) continue;
      const int fd = ::accept(listen_fd, nullptr, nullptr);
      if (fd < 0) continue;
      {
        std::lock_guard<std::mutex> lock(mu);
        ++in_flight;
      }
      std::thread([this, fd] {
        Serve(fd);
        std::lock_guard<std::mutex> lock(mu);
        if (--in_flight == 0) idle.notify_all();
      }).detach();
    }
  }
};

LocalHttpServer::LocalHttpServer(int port, Handler handler) : impl_(std::make_unique<Impl>()) {
  if (port < 0 || port > 65535) ThrowError("--port {}: expected 0..65535", port);
  impl_->handler = std::move(handler);
  impl_->owner = this;
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) ThrowError("viewer: socket: {}", std::strerror(errno));
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  // Loopback only: the viewer is never reachable from another host.
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) != 0 || ::listen(fd, 64) != 0) {
    const std::string why = std::strerror(errno);
    ::close(fd);
    ThrowError("viewer: 127.0.0.1:{}: {} (try another --port, or 0 for a free one)", port, why);
  }
  socklen_t len = sizeof(addr);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len);
  port_ = ntohs(addr.sin_port);
  impl_->listen_fd = fd;
  impl_->acceptor = std::thread([this] { impl_->AcceptLoop(); });
}

LocalHttpServer::~LocalHttpServer() {
  impl_->stop.store(true);
  impl_->acceptor.join();
  ::close(impl_->listen_fd);
  std::unique_lock<std::mutex> lock(impl_->mu);
  impl_->idle.wait(lock, [&] { return impl_->in_flight == 0; });
}

}  // namespace heft
