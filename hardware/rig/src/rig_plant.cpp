// The rig driver (rig_plant.h).
#include "maglev/rig/rig_plant.h"

#include "maglev/control/types.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <sstream>

namespace maglev::rig {

namespace {

std::string fixed_string(const char* s, std::size_t cap) {
  return std::string(s, ::strnlen(s, cap));
}

void copy_fixed(char* dst, const std::string& s, std::size_t cap) {
  std::memset(dst, 0, cap + 1);
  std::memcpy(dst, s.data(), std::min(s.size(), cap));
}

std::string ms_text(Clock::duration d) {
  std::ostringstream os;
  os.precision(3);
  os << std::chrono::duration<double, std::milli>(d).count() << " ms";
  return os.str();
}

std::string fault_text(const rig_fault& f) {
  std::string s = std::string("rig reported fault ") + rig_fault_name(f.code);
  const std::string detail = fixed_string(f.detail, RIG_FAULT_DETAIL_LEN);
  if (!detail.empty()) s += ": " + detail;
  return s;
}

}  // namespace

const char* fault_kind_name(RigFaultKind kind) {
  switch (kind) {
    case RigFaultKind::timeout: return "timeout";
    case RigFaultKind::disconnected: return "disconnected";
    case RigFaultKind::rig_fault: return "rig_fault";
    case RigFaultKind::sequence_gap: return "sequence_gap";
    case RigFaultKind::protocol: return "protocol";
  }
  return "unknown";
}

RigHello RigHello::from(const rig_hello& h) {
  RigHello r;
  r.rig_id = fixed_string(h.rig_id, RIG_ID_LEN);
  r.preset = fixed_string(h.preset, RIG_ID_LEN);
  r.fw_major = h.fw_major;
  r.fw_minor = h.fw_minor;
  r.fw_patch = h.fw_patch;
  r.sample_period_us = h.sample_period_us;
  r.command_min = h.command_min;
  r.command_max = h.command_max;
  r.command_rate_max = h.command_rate_max;
  r.watchdog_ms = h.watchdog_ms;
  r.cal_gain = h.cal_gain;
  r.cal_offset = h.cal_offset;
  return r;
}

rig_hello RigHello::to_wire() const {
  rig_hello h{};
  copy_fixed(h.rig_id, rig_id, RIG_ID_LEN);
  copy_fixed(h.preset, preset, RIG_ID_LEN);
  h.fw_major = static_cast<std::uint8_t>(fw_major);
  h.fw_minor = static_cast<std::uint8_t>(fw_minor);
  h.fw_patch = static_cast<std::uint8_t>(fw_patch);
  h.sample_period_us = sample_period_us;
  h.command_min = static_cast<float>(command_min);
  h.command_max = static_cast<float>(command_max);
  h.command_rate_max = static_cast<float>(command_rate_max);
  h.watchdog_ms = static_cast<std::uint16_t>(watchdog_ms);
  h.cal_gain = static_cast<float>(cal_gain);
  h.cal_offset = static_cast<float>(cal_offset);
  return h;
}

RigHello handshake(SerialLink& link, Clock::duration timeout) {
  const auto deadline = Clock::now() + timeout;
  rig_message req{};
  req.type = RIG_MSG_HELLO_REQUEST;
  for (;;) {
    try {
      link.send(req);
    } catch (const LinkError& e) {
      throw RigFault(RigFaultKind::disconnected, std::string("handshake on ") + link.device() + ": " + e.what());
    }
    const auto resend = std::min(deadline, Clock::now() + std::chrono::milliseconds(200));
    for (;;) {
      const WaitResult w = link.wait_message_until(resend);
      if (w.status == WaitStatus::disconnected)
        throw RigFault(RigFaultKind::disconnected,
                       "rig disconnected during the handshake on " + link.device() + ": " + link.disconnect_reason());
      if (w.status == WaitStatus::timeout) break;
      if (w.received.message.type == RIG_MSG_HELLO) return RigHello::from(w.received.message.u.hello);
    }
    if (Clock::now() >= deadline)
      throw RigFault(RigFaultKind::timeout, "no HELLO from the rig on " + link.device() + " within " + ms_text(timeout));
  }
}

RigPlant::RigPlant(SerialLink& link, const RigHello& hello, const RigConfig& config, double sample_time_s,
                   const RigPlantOptions& options)
    : link_(link), hello_(hello), config_(config), Ts_(sample_time_s), last_command_(control::kNaN) {
  if (!config.preset.empty() && hello.preset != config.preset)
    throw control::ParameterError("rig " + config.id + " says it is preset '" + hello.preset +
                                  "' but the rig config declares '" + config.preset + "'");
  if (!(std::isfinite(sample_time_s) && sample_time_s > 0))
    throw control::ParameterError("sample_time_s must be a finite number > 0");
  const double rig_us = static_cast<double>(hello.sample_period_us);
  if (hello.sample_period_us == 0 || std::abs(sample_time_s * 1e6 - rig_us) > 0.5) {
    std::ostringstream os;
    os << "the experiment's sample_time_s = " << sample_time_s << " s differs from rig " << config.id
       << "'s sample period " << rig_us * 1e-6 << " s (" << hello.sample_period_us
       << " µs); a physical rig runs at its own period: use sample_time_s = " << rig_us * 1e-6;
    throw control::ParameterError(os.str());
  }
  if (!(std::isfinite(hello.command_min) && std::isfinite(hello.command_max) && hello.command_min < hello.command_max))
    throw control::ParameterError("rig " + config.id + " declares an empty or non-finite command range");
  if (!(std::isfinite(hello.command_rate_max) && hello.command_rate_max >= 0))
    throw control::ParameterError("rig " + config.id + " declares a bad command rate limit");
  const Clock::duration period = std::chrono::microseconds(hello.sample_period_us);
  timeout_ = options.missing_sample_timeout ? *options.missing_sample_timeout
                                            : std::max<Clock::duration>(3 * period, std::chrono::milliseconds(5));
  latencies_.reserve(options.latency_reserve);
  write_times_.reserve(options.latency_reserve);
}

RigPlant::~RigPlant() {
  if (running_) safe(RIG_FAULT_SAFE_REQUESTED);
}

control::Measurement RigPlant::measurement_of(const rig_sample& s) const {
  control::Measurement m;
  if (config_.calibration)
    m.gap_m = config_.calibration->gain * static_cast<double>(s.raw_gap) + config_.calibration->offset;
  else
    m.gap_m = static_cast<double>(s.gap_m);
  if (s.raw_current != 0xFFFFu && std::isfinite(s.current_a)) m.current_A = static_cast<double>(s.current_a);
  return m;
}

void RigPlant::fail(RigFaultKind kind, const std::string& message, std::uint8_t rig_code, std::uint8_t safe_reason) {
  if (running_) {
    running_ = false;
    if (link_.connected()) {
      rig_message m{};
      m.type = RIG_MSG_SAFE;
      m.u.safe.reason = safe_reason;
      try {
        link_.send(m);
      } catch (const LinkError&) {
      }
    }
  }
  fault_.emplace(kind, message, rig_code);
  throw *fault_;
}

bool RigPlant::safe(std::uint8_t reason) {
  running_ = false;
  rig_message m{};
  m.type = RIG_MSG_SAFE;
  m.u.safe.reason = reason;
  try {
    link_.send(m);
    return true;
  } catch (const LinkError&) {
    return false;
  }
}

rig_sample RigPlant::wait_sample(std::uint32_t expected, Clock::duration timeout) {
  const auto deadline = Clock::now() + timeout;
  for (;;) {
    const WaitResult w = link_.wait_message_until(deadline);
    if (w.status == WaitStatus::disconnected)
      fail(RigFaultKind::disconnected, "rig " + config_.id + " disconnected: " + link_.disconnect_reason());
    if (w.status == WaitStatus::timeout) {
      std::ostringstream os;
      os << "no sample from rig " << config_.id << " within " << ms_text(timeout) << " ("
         << std::chrono::duration<double>(timeout).count() / Ts_ << " sample periods) waiting for seq " << expected;
      fail(RigFaultKind::timeout, os.str(), RIG_FAULT_NONE, RIG_FAULT_WATCHDOG);
    }
    const rig_message& m = w.received.message;
    switch (m.type) {
      case RIG_MSG_SAMPLE: {
        const rig_sample& s = m.u.sample;
        if (s.seq == expected) {
          last_arrival_ = w.received.arrival;
          last_sample_ = s;
          seq_ = s.seq;
          ++samples_;
          return s;
        }
        if (s.seq < expected) {   // stale or duplicate
          ++ignored_;
          break;
        }
        std::ostringstream os;
        os << "rig " << config_.id << " sample sequence gap: expected seq " << expected << ", got " << s.seq << " ("
           << (s.seq - expected) << " sample(s) missed)";
        fail(RigFaultKind::sequence_gap, os.str(), RIG_FAULT_NONE, RIG_FAULT_INTERNAL);
      }
      case RIG_MSG_FAULT:
        fail(RigFaultKind::rig_fault, fault_text(m.u.fault) + " (rig " + config_.id + ")", m.u.fault.code,
             m.u.fault.code);
      case RIG_MSG_HELLO:
        fail(RigFaultKind::protocol, "rig " + config_.id + " sent HELLO during a run (it restarted)");
      default:
        ++ignored_;   // heartbeats and anything else the server does not expect here
        break;
    }
  }
}

control::Measurement RigPlant::start() {
  fault_.reset();
  link_.clear_queue();
  rig_message m{};
  m.type = RIG_MSG_START;
  m.u.start.sample_period_us = 0;
  m.u.start.watchdog_ms = 0;
  running_ = true;
  seq_ = 0;
  samples_ = commands_ = saturations_ = ignored_ = 0;
  limited_pending_ = false;
  last_command_ = control::kNaN;
  latencies_.clear();
  write_times_.clear();
  try {
    link_.send(m);
  } catch (const LinkError& e) {
    fail(RigFaultKind::disconnected, "rig " + config_.id + ": " + e.what());
  }
  const rig_sample s = wait_sample(0, std::max<Clock::duration>(timeout_, std::chrono::milliseconds(250)));
  return measurement_of(s);
}

double RigPlant::clamp(double command, bool* clamped) const {
  double u = command;
  *clamped = false;
  if (!std::isfinite(u)) {
    u = std::isnan(last_command_) ? std::clamp(0.0, hello_.command_min, hello_.command_max) : last_command_;
    *clamped = true;
  }
  if (u < hello_.command_min) {
    u = hello_.command_min;
    *clamped = true;
  } else if (u > hello_.command_max) {
    u = hello_.command_max;
    *clamped = true;
  }
  if (hello_.command_rate_max > 0 && !std::isnan(last_command_)) {
    const double step = hello_.command_rate_max * Ts_;
    const double v = std::clamp(u, last_command_ - step, last_command_ + step);
    if (v != u) {
      u = v;
      *clamped = true;
    }
  }
  // What goes on the wire is a float: the recorded command is that value.
  return static_cast<double>(static_cast<float>(u));
}

double RigPlant::limit_command(double command, bool* limited) {
  const double u = clamp(command, limited);
  limited_pending_ = *limited;
  return u;
}

control::Measurement RigPlant::apply(double command) {
  if (fault_) throw *fault_;
  if (!running_) throw RigFault(RigFaultKind::protocol, "rig " + config_.id + ": apply() without a running start()");
  bool clamped = false;
  const double u = clamp(command, &clamped);
  if (clamped || limited_pending_) ++saturations_;
  limited_pending_ = false;
  rig_message m{};
  m.type = RIG_MSG_COMMAND;
  m.u.command.seq = seq_;
  m.u.command.value = static_cast<float>(u);
  const auto before_write = Clock::now();
  try {
    link_.send(m);
  } catch (const LinkError& e) {
    fail(RigFaultKind::disconnected, "rig " + config_.id + ": " + e.what());
  }
  const auto sent = Clock::now();
  latencies_.push_back(std::chrono::duration<double>(sent - last_arrival_).count());
  write_times_.push_back(std::chrono::duration<double>(sent - before_write).count());
  last_command_ = static_cast<double>(m.u.command.value);
  ++commands_;
  const rig_sample s = wait_sample(seq_ + 1, timeout_);
  return measurement_of(s);
}

namespace {
LatencySummary summarize(const std::vector<double>& values) {
  LatencySummary r;
  r.count = values.size();
  if (values.empty()) return r;
  std::vector<double> v(values.begin(), values.end());
  std::sort(v.begin(), v.end());
  auto q = [&](double p) {
    // nearest rank: the smallest value with at least p of the samples at or below it
    const auto rank = static_cast<std::size_t>(std::ceil(p * static_cast<double>(v.size())));
    return v[std::min(v.size(), std::max<std::size_t>(rank, 1)) - 1];
  };
  r.p50_s = q(0.50);
  r.p99_s = q(0.99);
  r.max_s = v.back();
  double sum = 0;
  for (double x : v) sum += x;
  r.mean_s = sum / static_cast<double>(v.size());
  return r;
}
}  // namespace

LatencySummary RigPlant::latency_summary() const { return summarize(latencies_); }
LatencySummary RigPlant::write_time_summary() const { return summarize(write_times_); }

}  // namespace maglev::rig
