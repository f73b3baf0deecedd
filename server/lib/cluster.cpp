// ClusterMember and the internal address helpers (cluster.h).
#include "maglev/server/cluster.h"

#include "maglev/control/version.h"
#include "maglev/server/wall_clock.h"
#include "thread_name.h"

#include <sodium.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>

namespace maglev::server {

std::optional<InternalAddress> parse_internal_url(const std::string& url) {
  constexpr std::string_view scheme = "http://";
  if (url.size() > 300 || url.rfind(scheme, 0) != 0) return std::nullopt;
  std::string_view rest = std::string_view(url).substr(scheme.size());
  if (!rest.empty() && rest.back() == '/') rest.remove_suffix(1);
  const auto colon = rest.rfind(':');
  if (colon == std::string_view::npos || colon == 0) return std::nullopt;
  const std::string_view host = rest.substr(0, colon), port = rest.substr(colon + 1);
  auto host_char = [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_' || c == '[' || c == ']' ||
           c == ':';
  };
  if (!std::all_of(host.begin(), host.end(), host_char)) return std::nullopt;
  unsigned value = 0;
  const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
  if (ec != std::errc() || end != port.data() + port.size() || value == 0 || value > 65535) return std::nullopt;
  std::string name(host);
  if (name.size() > 2 && name.front() == '[' && name.back() == ']') name = name.substr(1, name.size() - 2);   // [::1]
  return InternalAddress{name, static_cast<unsigned short>(value)};
}

std::string check_server_id(const std::string& id) {
  if (id.empty() || id.size() > 64) return "must be 1 to 64 characters";
  auto ok = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-'; };
  if (!std::all_of(id.begin(), id.end(), ok)) return "may hold only A-Z, a-z, 0-9, '.', '_' and '-'";
  return "";
}

std::string generate_server_id() {
  char host[256] = {};
  if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
  std::string name;
  for (const char* p = host; *p != '\0' && name.size() < 40; ++p)
    name += std::isalnum(static_cast<unsigned char>(*p)) || *p == '-' || *p == '.' ? *p : '-';
  if (name.empty()) name = "lab";
  unsigned char b[4];
  randombytes_buf(b, sizeof b);
  char hex[9];
  sodium_bin2hex(hex, sizeof hex, b, sizeof b);
  return name + "-" + hex;
}

ClusterMember::ClusterMember(Store& store, const ServerOptions& options, Log log)
    : store_(store), id_(options.server_id), lease_s_(options.lease_s), log_(std::move(log)) {}

ClusterMember::~ClusterMember() { stop(); }

int ClusterMember::recover(bool alone) {
  const std::int64_t now = unix_ms();
  int aborted = 0;
  auto& cluster = store_.cluster();
  for (const auto& s : cluster.servers()) {
    if (s.id == id_ || (!alone && s.lease_until_ms > now)) continue;
    // A server that is gone: with a lease that ran out, or (alone) any earlier one. Its lease is
    // made to have run out, so that reap_server takes it.
    if (alone) cluster.renew_lease(s.id, now);
    const auto r = cluster.reap_server(s.id, "the server stopped while the run was live (server " + s.id + ")", now);
    aborted += r.runs_aborted;
    if (log_ && (r.runs_aborted > 0 || r.jobs_requeued > 0))
      log_("server " + s.id + " is gone: " + std::to_string(r.runs_aborted) + " live run(s) marked aborted, " +
           std::to_string(r.jobs_requeued) + " grading job(s) queued again");
  }
  aborted += cluster.abort_orphaned_runs("the server stopped while the run was live", now);
  return aborted;
}

void ClusterMember::start(const std::string& internal_url) {
  internal_url_ = internal_url;
  const std::int64_t now = unix_ms();
  store_.cluster().register_server(
      {id_, internal_url_, maglev::software_version(), now, now + static_cast<std::int64_t>(lease_s_ * 1000.0)});
  if (!own_rigs_.empty()) store_.cluster().serve_rigs(id_, own_rigs_);
  registered_ = true;
  thread_ = std::thread([this] {
    name_this_thread("mlab-cluster");
    const auto period = std::chrono::duration<double>(lease_s_ / 3.0);
    std::unique_lock lock(mutex_);
    while (!stopping_) {
      wake_.wait_for(lock, period, [this] { return stopping_; });
      if (stopping_) break;
      lock.unlock();
      housekeep();
      lock.lock();
    }
  });
}

void ClusterMember::housekeep() {
  const std::int64_t now = unix_ms();
  try {
    auto& cluster = store_.cluster();
    if (!cluster.renew_lease(id_, now + static_cast<std::int64_t>(lease_s_ * 1000.0))) {
      // The others found this server's lease run out (it stalled, or lost the database) and
      // ended its runs: it comes back under the same id; its sessions' runs stay aborted.
      if (log_) log_("cluster: this server's lease had run out and other servers ended its live runs; registering again");
      cluster.register_server({id_, internal_url_, maglev::software_version(), now, now + static_cast<std::int64_t>(lease_s_ * 1000.0)});
      if (!own_rigs_.empty()) cluster.serve_rigs(id_, own_rigs_);
    }
    reap(now);
  } catch (const std::exception& e) {
    if (log_) log_(std::string("cluster: ") + e.what());
  }
}

void ClusterMember::reap(std::int64_t now_ms) {
  auto& cluster = store_.cluster();
  for (const auto& id : cluster.expired_servers(now_ms)) {
    if (id == id_) continue;
    const auto r = cluster.reap_server(id, "the server holding the session stopped answering (server " + id +
                                               ": its lease ran out)",
                                       now_ms);
    if (log_ && (r.runs_aborted > 0 || r.jobs_requeued > 0 || r.sessions > 0))
      log_("cluster: server " + id + " stopped renewing its lease: " + std::to_string(r.runs_aborted) +
           " live run(s) marked aborted, " + std::to_string(r.jobs_requeued) + " grading job(s) queued again, " +
           std::to_string(r.sessions) + " session(s) forgotten");
  }
}

void ClusterMember::stop() {
  {
    std::lock_guard lock(mutex_);
    if (stopping_) return;
    stopping_ = true;
  }
  wake_.notify_all();
  if (thread_.joinable()) thread_.join();
  if (registered_) {
    try {
      store_.cluster().deregister_server(id_);
    } catch (const std::exception& e) {
      if (log_) log_(std::string("cluster: ") + e.what());
    }
  }
}

std::optional<LiveSessionRecord> ClusterMember::held_elsewhere(const std::string& session_id) {
  auto s = store_.cluster().find_live_session(session_id);
  if (!s || s->server_id == id_ || s->lease_until_ms <= unix_ms()) return std::nullopt;
  return s;
}

}  // namespace maglev::server
