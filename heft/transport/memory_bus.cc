#include "heft/transport/memory_bus.h"

#include <chrono>
#include <condition_variable>
#include <deque>
#include <map>
#include <mutex>
#include <set>
#include <vector>

namespace heft::transport {
namespace {

using Clock = std::chrono::steady_clock;

struct ReaderQueue {
  TopicQos qos;
  std::deque<Sample> samples;
};

struct WriterState {
  TopicQos qos;
  // Transient-local history: the newest `depth` samples per key.
  std::map<std::string, std::deque<std::string>> history;
};

struct Topic {
  std::set<ReaderQueue*> readers;
  std::set<WriterState*> writers;
};

struct Registry {
  std::mutex mu;
  std::condition_variable changed;
  std::map<std::string, Topic> topics;
};

// Appends honoring the reader's history: keep-last drops the oldest of the key.
void Deliver(ReaderQueue* q, std::string_view key, std::string_view payload) {
  if (q->qos.history_depth > 0) {
    int same = 0;
    for (const auto& s : q->samples) same += s.key == key;
    while (same >= q->qos.history_depth) {
      for (auto it = q->samples.begin(); it != q->samples.end(); ++it) {
        if (it->key == key) {
          q->samples.erase(it);
          break;
        }
      }
      --same;
    }
  }
  q->samples.push_back(Sample{std::string(key), std::string(payload)});
}

bool Full(const ReaderQueue* q) {
  return q->qos.history_depth == 0 && static_cast<int>(q->samples.size()) >= q->qos.max_queued_samples;
}

class MemoryWriter : public Writer {
 public:
  MemoryWriter(std::shared_ptr<Registry> reg, std::string topic, const TopicQos& qos)
      : reg_(std::move(reg)), topic_(std::move(topic)) {
    state_.qos = qos;
    std::lock_guard<std::mutex> lock(reg_->mu);
    reg_->topics[topic_].writers.insert(&state_);
  }
  ~MemoryWriter() override {
    std::lock_guard<std::mutex> lock(reg_->mu);
    reg_->topics[topic_].writers.erase(&state_);
    reg_->changed.notify_all();
  }
  bool Write(std::string_view key, std::string_view payload) override {
    std::unique_lock<std::mutex> lock(reg_->mu);
    auto& topic = reg_->topics[topic_];
    const bool reliable = state_.qos.reliability == Reliability::kReliable;
    if (reliable && state_.qos.history_depth == 0) {
      const auto deadline = Clock::now() + std::chrono::duration<double>(state_.qos.max_blocking_s);
      auto any_full = [&] {
        for (auto* r : topic.readers) {
          if (r->qos.reliability == Reliability::kReliable && Full(r)) return true;
        }
        return false;
      };
      while (any_full()) {
        if (reg_->changed.wait_until(lock, deadline) == std::cv_status::timeout && any_full()) return false;
      }
    }
    for (auto* r : topic.readers) {
      if (Full(r)) continue;  // best effort (a reliable full reader was waited for above)
      Deliver(r, key, payload);
    }
    if (state_.qos.durability == Durability::kTransientLocal) {
      auto& h = state_.history[std::string(key)];
      h.emplace_back(payload);
      const int depth = state_.qos.history_depth > 0 ? state_.qos.history_depth : state_.qos.max_queued_samples;
      while (static_cast<int>(h.size()) > depth) h.pop_front();
    }
    reg_->changed.notify_all();
    return true;
  }
  int matched_readers() const override {
    std::lock_guard<std::mutex> lock(reg_->mu);
    return static_cast<int>(reg_->topics[topic_].readers.size());
  }
  const std::string& topic() const override { return topic_; }

 private:
  std::shared_ptr<Registry> reg_;
  std::string topic_;
  WriterState state_;
};

class MemoryReader : public Reader {
 public:
  MemoryReader(std::shared_ptr<Registry> reg, std::string topic, const TopicQos& qos)
      : reg_(std::move(reg)), topic_(std::move(topic)) {
    queue_.qos = qos;
    std::lock_guard<std::mutex> lock(reg_->mu);
    auto& t = reg_->topics[topic_];
    if (qos.durability == Durability::kTransientLocal) {
      for (auto* w : t.writers) {
        if (w->qos.durability != Durability::kTransientLocal) continue;
        for (const auto& [key, payloads] : w->history) {
          for (const auto& p : payloads) Deliver(&queue_, key, p);
        }
      }
    }
    t.readers.insert(&queue_);
  }
  ~MemoryReader() override {
    std::lock_guard<std::mutex> lock(reg_->mu);
    reg_->topics[topic_].readers.erase(&queue_);
    reg_->changed.notify_all();
  }
  bool Take(Sample* sample, double timeout_s) override {
    std::unique_lock<std::mutex> lock(reg_->mu);
    const auto deadline = Clock::now() + std::chrono::duration<double>(std::max(0.0, timeout_s));
    while (queue_.samples.empty()) {
      if (reg_->changed.wait_until(lock, deadline) == std::cv_status::timeout && queue_.samples.empty()) return false;
    }
    *sample = std::move(queue_.samples.front());
    queue_.samples.pop_front();
    reg_->changed.notify_all();  // room for a blocked writer
    return true;
  }
  int matched_writers() const override {
    std::lock_guard<std::mutex> lock(reg_->mu);
    return static_cast<int>(reg_->topics[topic_].writers.size());
  }
  const std::string& topic() const override { return topic_; }

 private:
  std::shared_ptr<Registry> reg_;
  std::string topic_;
  ReaderQueue queue_;
};

class MemoryBus : public Bus {
 public:
  std::unique_ptr<Writer> CreateWriter(const std::string& topic, const TopicQos& qos) override {
    return std::make_unique<MemoryWriter>(reg_, topic, qos);
  }
  std::unique_ptr<Reader> CreateReader(const std::string& topic, const TopicQos& qos) override {
    return std::make_unique<MemoryReader>(reg_, topic, qos);
  }
  std::string Describe() const override { return "memory"; }

 private:
  std::shared_ptr<Registry> reg_ = std::make_shared<Registry>();
};

}  // namespace

std::shared_ptr<Bus> MakeMemoryBus() { return std::make_shared<MemoryBus>(); }

}  // namespace heft::transport
