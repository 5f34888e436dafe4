#include "heft/transport/health_file.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>

#include "heft/transport/memory_bus.h"
#include "heft/transport/topics.h"

namespace heft::transport {
namespace {

namespace fs = std::filesystem;

// MakeMemoryBus shares its bus; WithHealthFile takes ownership of one.
class SharedBus : public Bus {
 public:
  explicit SharedBus(std::shared_ptr<Bus> bus) : bus_(std::move(bus)) {}
  std::unique_ptr<Writer> CreateWriter(const std::string& t, const TopicQos& q) override {
    return bus_->CreateWriter(t, q);
  }
  std::unique_ptr<Reader> CreateReader(const std::string& t, const TopicQos& q) override {
    return bus_->CreateReader(t, q);
  }
  std::string Describe() const override { return bus_->Describe(); }

 private:
  std::shared_ptr<Bus> bus_;
};

fs::path TempPath(const std::string& name) {
  return fs::temp_directory_path() / (name + "_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) +
                                      "_" + std::to_string(std::chrono::steady_clock::now().time_since_epoch().count()));
}

TEST(HealthFile, StatusWritesTouchTheFileOtherTopicsDoNot) {
  const fs::path path = TempPath("heft_health");
  auto memory = MakeMemoryBus();
  auto bus = WithHealthFile(std::make_unique<SharedBus>(memory), path.string());
  auto reader = bus->CreateReader(kStatusTopic, StatusQos());
  auto other = bus->CreateWriter("heft_other", TopicQos());
  ASSERT_TRUE(other->Write("k", "x"));
  EXPECT_FALSE(fs::exists(path));
  auto status = bus->CreateWriter(kStatusTopic, StatusQos());
  EXPECT_EQ(status->topic(), kStatusTopic);
  ASSERT_TRUE(status->Write("svc", "beat"));
  ASSERT_TRUE(fs::exists(path));
  std::ifstream in(path);
  double wall = 0;
  in >> wall;
  const double now = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  EXPECT_NEAR(wall, now, 5.0);
  // The sample still reaches readers unchanged.
  Sample s;
  ASSERT_TRUE(reader->Take(&s, 1.0));
  EXPECT_EQ(s.payload, "beat");
  fs::remove(path);
  // Rate-limited to once a second: a second beat right away leaves no file.
  ASSERT_TRUE(status->Write("svc", "beat2"));
  EXPECT_FALSE(fs::exists(path));
  std::this_thread::sleep_for(std::chrono::milliseconds(1100));
  ASSERT_TRUE(status->Write("svc", "beat3"));
  EXPECT_TRUE(fs::exists(path));
  fs::remove(path);
}

TEST(HealthFile, EmptyPathOrUnsetVariableLeavesTheBusAsItIs) {
  auto memory = MakeMemoryBus();
  Bus* raw = new SharedBus(memory);
  auto same = WithHealthFile(std::unique_ptr<Bus>(raw), "");
  EXPECT_EQ(same.get(), raw);
  ::unsetenv("HEFT_HEALTH_FILE");
  auto unchanged = WithHealthFileFromEnv(std::move(same));
  EXPECT_EQ(unchanged.get(), raw);
}

}  // namespace
}  // namespace heft::transport
