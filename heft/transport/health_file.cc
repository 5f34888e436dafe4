#include "heft/transport/health_file.h"

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <utility>

#include "heft/transport/topics.h"

namespace heft::transport {
namespace {

class HealthFile {
 public:
  explicit HealthFile(std::string path) : path_(std::move(path)) {}

  void Touch() {
    const auto now = std::chrono::steady_clock::now();
    std::lock_guard<std::mutex> lock(mu_);
    if (touched_ && now - last_ < std::chrono::seconds(1)) return;
    touched_ = true;
    last_ = now;
    if (std::FILE* f = std::fopen(path_.c_str(), "w")) {
      const double wall = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
      std::fprintf(f, "%.3f\n", wall);
      std::fclose(f);
    }
  }

 private:
  std::string path_;
  std::mutex mu_;
  bool touched_ = false;
  std::chrono::steady_clock::time_point last_;
};

class HealthWriter : public Writer {
 public:
  HealthWriter(std::unique_ptr<Writer> inner, std::shared_ptr<HealthFile> file)
      : inner_(std::move(inner)), file_(std::move(file)) {}
  bool Write(std::string_view key, std::string_view payload) override {
    const bool ok = inner_->Write(key, payload);
    if (ok) file_->Touch();
    return ok;
  }
  int matched_readers() const override { return inner_->matched_readers(); }
  const std::string& topic() const override { return inner_->topic(); }

 private:
  std::unique_ptr<Writer> inner_;
  std::shared_ptr<HealthFile> file_;
};

class HealthBus : public Bus {
 public:
  HealthBus(std::unique_ptr<Bus> inner, const std::string& path)
      : inner_(std::move(inner)), file_(std::make_shared<HealthFile>(path)) {}
  std::unique_ptr<Writer> CreateWriter(const std::string& topic, const TopicQos& qos) override {
    auto w = inner_->CreateWriter(topic, qos);
    if (topic != kStatusTopic) return w;
    return std::make_unique<HealthWriter>(std::move(w), file_);
  }
  std::unique_ptr<Reader> CreateReader(const std::string& topic, const TopicQos& qos) override {
    return inner_->CreateReader(topic, qos);
  }
  std::string Describe() const override { return inner_->Describe(); }

 private:
  std::unique_ptr<Bus> inner_;
  std::shared_ptr<HealthFile> file_;
};

}  // namespace

std::unique_ptr<Bus> WithHealthFile(std::unique_ptr<Bus> bus, const std::string& path) {
  if (path.empty()) return bus;
  return std::make_unique<HealthBus>(std::move(bus), path);
}

std::unique_ptr<Bus> WithHealthFileFromEnv(std::unique_ptr<Bus> bus) {
  const char* path = std::getenv("HEFT_HEALTH_FILE");
  return WithHealthFile(std::move(bus), path != nullptr ? path : "");
}

}  // namespace heft::transport
