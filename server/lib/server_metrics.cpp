// Prometheus text exposition of the server's counters.
#include "maglev/server/server_metrics.h"

#include <sstream>

namespace maglev::server {

void ServerMetrics::observe_request(const std::string& method, const std::string& route, int status,
                                    double seconds) {
  std::lock_guard lock(mutex_);
  ++requests_[method + "|" + route + "|" + std::to_string(status)];
  Histogram& h = latency_[method + "|" + route];
  for (size_t i = 0; i < kBuckets.size(); ++i)
    if (seconds <= kBuckets[i]) ++h.buckets[i];
  ++h.count;
  h.sum += seconds;
}

namespace {
void split(const std::string& key, std::string& a, std::string& b, std::string* c) {
  const auto p = key.find('|');
  a = key.substr(0, p);
  const auto q = key.find('|', p + 1);
  b = key.substr(p + 1, q == std::string::npos ? std::string::npos : q - p - 1);
  if (c) *c = q == std::string::npos ? "" : key.substr(q + 1);
}
}  // namespace

std::string ServerMetrics::prometheus_text() {
  std::ostringstream os;
  auto gauge = [&](const char* name, const char* help, const char* type, std::int64_t v) {
    os << "# HELP " << name << " " << help << "\n# TYPE " << name << " " << type << "\n" << name << " " << v << "\n";
  };
  gauge("maglev_sessions_live", "Real-time sessions now live (created, running or paused).", "gauge", sessions_live);
  gauge("maglev_sessions_started_total", "Real-time sessions started.", "counter", sessions_started);
  gauge("maglev_samples_total", "Control samples computed by real-time sessions.", "counter", samples);
  gauge("maglev_late_ticks_total", "Samples computed more than max(Ts, 1 ms) after their due time.", "counter",
        late_ticks);
  gauge("maglev_frames_sent_total", "WebSocket sample frames queued to viewers.", "counter", frames_sent);
  gauge("maglev_frames_dropped_total", "WebSocket sample frames dropped for slow viewers.", "counter", frames_dropped);
  gauge("maglev_viewers", "WebSocket viewers connected.", "gauge", viewers);
  gauge("maglev_ws_messages_dropped_total", "WebSocket text messages (events, pongs) dropped for viewers whose queue was full.",
        "counter", ws_messages_dropped);
  gauge("maglev_store_queue", "Storage jobs waiting for the writer thread.", "gauge", store_queue);
  gauge("maglev_store_errors_total", "Storage jobs given up after every try (a trace chunk's ends its session).", "counter", store_errors);
  gauge("maglev_store_retries_total", "Storage jobs tried again after a failure.", "counter", store_retries);
  gauge("maglev_store_queue_bytes", "Bytes of storage jobs waiting for the writer thread.", "gauge", store_queue_bytes);
  std::lock_guard lock(mutex_);
  os << "# HELP maglev_http_requests_total HTTP requests by method, route and status.\n"
        "# TYPE maglev_http_requests_total counter\n";
  for (const auto& [key, n] : requests_) {
    std::string m, r, s;
    split(key, m, r, &s);
    os << "maglev_http_requests_total{method=\"" << m << "\",route=\"" << r << "\",status=\"" << s << "\"} " << n
       << "\n";
  }
  os << "# HELP maglev_http_request_duration_seconds HTTP request handling time.\n"
        "# TYPE maglev_http_request_duration_seconds histogram\n";
  for (const auto& [key, h] : latency_) {
    std::string m, r;
    split(key, m, r, nullptr);
    const std::string labels = "method=\"" + m + "\",route=\"" + r + "\"";
    for (size_t i = 0; i < kBuckets.size(); ++i)
      os << "maglev_http_request_duration_seconds_bucket{" << labels << ",le=\"" << kBuckets[i] << "\"} "
         << h.buckets[i] << "\n";
    os << "maglev_http_request_duration_seconds_bucket{" << labels << ",le=\"+Inf\"} " << h.count << "\n";
    os << "maglev_http_request_duration_seconds_sum{" << labels << "} " << h.sum << "\n";
    os << "maglev_http_request_duration_seconds_count{" << labels << "} " << h.count << "\n";
  }
  return os.str();
}

}  // namespace maglev::server
