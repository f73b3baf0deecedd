// Counters and histograms of the server, written as Prometheus text at GET /metrics.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>

namespace maglev::server {

class ServerMetrics {
 public:
  // One finished HTTP request: route pattern ("/api/runs/{id}"), method, status, seconds.
  void observe_request(const std::string& method, const std::string& route, int status, double seconds);

  std::atomic<std::int64_t> sessions_live{0};
  std::atomic<std::int64_t> sessions_started{0};
  std::atomic<std::int64_t> samples{0};
  std::atomic<std::int64_t> late_ticks{0};
  std::atomic<std::int64_t> frames_sent{0};
  std::atomic<std::int64_t> frames_dropped{0};
  std::atomic<std::int64_t> viewers{0};
  std::atomic<std::int64_t> ws_messages_dropped{0};
  std::atomic<std::int64_t> store_queue{0};
  std::atomic<std::int64_t> store_errors{0};
  std::atomic<std::int64_t> store_retries{0};
  std::atomic<std::int64_t> store_queue_bytes{0};

  std::string prometheus_text();

 private:
  static constexpr std::array<double, 10> kBuckets = {0.0005, 0.001, 0.0025, 0.005, 0.01,
                                                      0.025, 0.05, 0.1, 0.5, 2.5};
  struct Histogram {
    std::array<std::int64_t, kBuckets.size()> buckets{};
    std::int64_t count = 0;
    double sum = 0;
  };
  std::mutex mutex_;
  std::map<std::string, std::int64_t> requests_;   // method|route|status → count
  std::map<std::string, Histogram> latency_;       // method|route → histogram
};

}  // namespace maglev::server
