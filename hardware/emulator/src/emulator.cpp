// maglev-rig-emulator (emulator.h): the firmware's behaviour over a pseudo-terminal, with the
// simulated twin as the plant.
#include "maglev/rig/emulator.h"

#include "maglev/config/experiment.h"
#include "maglev/config/json_text.h"
#include "maglev/rig/termios_speed.h"
#include "maglev/sim/simulated_rig.h"

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <condition_variable>
#include <cstring>
#include <fstream>
#include <mutex>
#include <random>
#include <sstream>
#include <stdexcept>
#include <thread>

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <stdlib.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

namespace maglev::rig {

namespace {

using nlohmann::json;
constexpr std::int64_t kHeartbeatNs = 200'000'000;

std::int64_t mono_ns() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

void sleep_until_ns(std::int64_t t) {
  timespec ts{};
  ts.tv_sec = static_cast<time_t>(t / 1'000'000'000);
  ts.tv_nsec = static_cast<long>(t % 1'000'000'000);
  while (::clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

void copy_fixed(char* dst, const std::string& s, std::size_t cap) {
  std::memset(dst, 0, cap + 1);
  std::memcpy(dst, s.data(), std::min(s.size(), cap));
}


std::string sys_error(const std::string& call) { return call + " failed: " + std::strerror(errno); }

}  // namespace

struct Emulator::Impl {
  EmulatorOptions opt;
  config::Experiment ex;
  std::unique_ptr<sim::SimulatedRig> plant;
  bool has_current = false;
  double Ts = 0.0;
  std::int64_t period_ns = 0;
  rig_hello hello{};
  int fd = -1;
  std::string pty;

  std::thread reader, ticker;
  std::atomic<bool> stopping{false};
  std::atomic<bool> finished{false};
  std::atomic<bool> muted{false};
  std::atomic<bool> reader_done{false};
  std::int64_t t0_ns = 0;

  mutable std::mutex mu;   // everything below
  std::condition_variable cv;
  bool start_request = false;
  bool sampling = false;
  bool output_zero = true;
  double held = 0.0;     // the output
  double target = 0.0;   // the newest valid command (held differs while rate-limited)
  int run_watchdog_ms = 50;
  std::int64_t held_seq = -1;
  std::int64_t current_seq = -1;   // the last sample produced in this run
  std::int64_t last_valid_ns = 0;
  std::uint32_t heartbeat_seq = 0;
  EmulatorStats stats{};
  std::vector<std::uint8_t> faults;

  std::mutex write_mu;   // frame writes; garbage state
  std::mt19937_64 garbage_rng;
  long frames_total = 0;

  // ---- output
  void write_frame(const rig_message& m) {
    std::uint8_t frame[RIG_MAX_FRAME];
    const std::size_t len = rig_encode(&m, frame, sizeof frame);
    if (len == 0) return;
    std::lock_guard lock(write_mu);
    if (muted.load() || fd < 0) return;
    ++frames_total;
    if (opt.garbage_every > 0 && frames_total % opt.garbage_every == 0) {
      std::uint8_t junk[8];
      for (auto& b : junk) b = static_cast<std::uint8_t>(garbage_rng());
      junk[2] = 0x00;   // a delimiter inside the junk: a short bad frame
      junk[7] = 0x00;   // and one at its end, so the real frame after it starts clean
      write_all(junk, sizeof junk);
      std::lock_guard s(mu);
      ++stats.garbage_bursts;
    }
    if (!write_all(frame, len)) {
      std::lock_guard s(mu);
      ++stats.frames_unsent;
    }
  }

  bool write_all(const std::uint8_t* p, std::size_t n) {
    std::size_t done = 0;
    while (done < n) {
      const ssize_t w = ::write(fd, p + done, n - done);
      if (w > 0) {
        done += static_cast<std::size_t>(w);
        continue;
      }
      if (w < 0 && errno == EINTR) continue;
      if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK) && done > 0) {
        pollfd pf{fd, POLLOUT, 0};
        (void)::poll(&pf, 1, 5);
        continue;
      }
      return false;   // would block with nothing written (nobody reads), or the pty is gone
    }
    return true;
  }

  void send_fault(std::uint8_t code, const std::string& detail) {
    rig_message m{};
    m.type = RIG_MSG_FAULT;
    m.u.fault.code = code;
    copy_fixed(m.u.fault.detail, detail, RIG_FAULT_DETAIL_LEN);
    {
      std::lock_guard lock(mu);
      ++stats.faults_sent;
      if (code == RIG_FAULT_WATCHDOG) ++stats.watchdog_faults;
      faults.push_back(code);
    }
    write_frame(m);
  }

  // ---- input
  void on_message(const rig_message& m) {
    switch (m.type) {
      case RIG_MSG_HELLO_REQUEST: {
        rig_message r{};
        r.type = RIG_MSG_HELLO;
        r.u.hello = hello;
        {
          std::lock_guard lock(mu);
          ++stats.hellos_sent;
        }
        write_frame(r);
        break;
      }
      case RIG_MSG_START: {
        const rig_start& s = m.u.start;
        if (s.sample_period_us != 0 && s.sample_period_us != hello.sample_period_us) {
          {   // the plant is integrated at the document's sample time: no other period
            std::lock_guard lock(mu);
            sampling = false;
            output_zero = true;
            held = target = 0.0;
          }
          send_fault(RIG_FAULT_INTERNAL, "period " + std::to_string(s.sample_period_us) + " us not supported");
          break;
        }
        std::lock_guard lock(mu);
        start_request = true;
        run_watchdog_ms = s.watchdog_ms != 0 ? s.watchdog_ms : opt.watchdog_ms;
        sampling = false;   // a START while sampling restarts the run
        cv.notify_all();
        break;
      }
      case RIG_MSG_SAFE: {
        {
          std::lock_guard lock(mu);
          sampling = false;
          start_request = false;
          output_zero = true;
          held = target = 0.0;
        }
        send_fault(RIG_FAULT_SAFE_REQUESTED, rig_fault_name(m.u.safe.reason));
        break;
      }
      case RIG_MSG_COMMAND: on_command(m.u.command); break;
      default: break;   // heartbeats from the server, anything else: ignored
    }
  }

  void on_command(const rig_command& c) {
    std::string range_fault;
    {
      std::lock_guard lock(mu);
      const auto seq = static_cast<std::int64_t>(c.seq);
      if (!sampling || seq > current_seq || seq <= held_seq) {
        ++stats.commands_ignored;
        return;
      }
      const float v = c.value;
      if (!std::isfinite(v) || v < hello.command_min || v > hello.command_max) {
        ++stats.commands_out_of_range;
        sampling = false;
        output_zero = true;
        held = target = 0.0;
        std::ostringstream os;
        os.precision(4);
        os << "cmd " << v << " not in [" << hello.command_min << "," << hello.command_max << "]";
        range_fault = os.str();
      } else {
        target = v;
        if (opt.command_rate_max > 0) {
          // the output moves toward the command by at most rate · period per sample
          const double step = opt.command_rate_max * Ts;
          const double from = output_zero ? 0.0 : held;
          if (std::abs(target - from) > step * (1 + 1e-6) + 1e-7) {
            held = std::clamp(target, from - step, from + step);
            ++stats.commands_rate_clamped;
          } else {
            held = target;
          }
        } else {
          held = target;
        }
        held_seq = seq;
        output_zero = false;
        last_valid_ns = mono_ns();
        ++stats.commands_received;
        if (opt.wait_for_command_ms > 0) cv.notify_all();
        return;
      }
    }
    send_fault(RIG_FAULT_COMMAND_RANGE, range_fault);
  }

  void reader_loop() {
    if (opt.realtime_priority) {
      sched_param sp{};
      sp.sched_priority = 20;
      (void)pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    }
    rig_decoder dec;
    rig_decoder_init(&dec);
    std::uint8_t buf[512];
    while (!stopping.load()) {
      pollfd pf{fd, POLLIN, 0};
      const int r = ::poll(&pf, 1, 20);
      if (r <= 0) continue;
      if (!(pf.revents & POLLIN)) {   // no client on the slave side (POLLHUP): wait for one
        ::usleep(5000);
        continue;
      }
      const ssize_t n = ::read(fd, buf, sizeof buf);
      if (n <= 0) {
        if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
        ::usleep(5000);   // EIO: the client closed the slave; another may open it
        continue;
      }
      if (muted.load()) continue;
      for (ssize_t i = 0; i < n; ++i) {
        rig_message m{};
        if (rig_decoder_feed(&dec, buf[i], &m) == RIG_DECODE_MESSAGE) on_message(m);
      }
    }
    reader_done = true;
  }

  // ---- the clock
  bool check_timed_faults() {   // true when the ticker must stop (disconnect)
    const double el = static_cast<double>(mono_ns() - t0_ns) * 1e-9;
    if (opt.disconnect_after_s >= 0 && el >= opt.disconnect_after_s) {
      muted = true;
      stopping = true;
      // the reader leaves its poll within 20 ms; close the fd only then (no read of a reused fd)
      for (int i = 0; i < 200 && !reader_done.load(); ++i) ::usleep(1000);
      {
        std::lock_guard lock(write_mu);
        if (fd >= 0 && reader_done.load()) {
          ::close(fd);
          fd = -1;
        }
      }
      finished = true;
      std::lock_guard lock(mu);
      sampling = false;
      cv.notify_all();
      return true;
    }
    if (opt.stop_answering_after_s >= 0 && el >= opt.stop_answering_after_s) muted = true;
    return false;
  }

  std::int64_t next_timed_fault_ns() const {
    std::int64_t t = INT64_MAX;
    if (opt.disconnect_after_s >= 0)
      t = std::min(t, t0_ns + static_cast<std::int64_t>(opt.disconnect_after_s * 1e9));
    if (opt.stop_answering_after_s >= 0 && !muted.load())
      t = std::min(t, t0_ns + static_cast<std::int64_t>(opt.stop_answering_after_s * 1e9));
    return t;
  }

  rig_message sample_message(const control::Measurement& meas, std::uint32_t seq, std::int64_t now) {
    rig_message m{};
    m.type = RIG_MSG_SAMPLE;
    rig_sample& s = m.u.sample;
    s.seq = seq;
    s.rig_time_us = static_cast<std::uint32_t>(static_cast<std::uint64_t>((now - t0_ns) / 1000) & 0xFFFFFFFFu);
    const double raw = std::round((meas.gap_m - hello.cal_offset) / hello.cal_gain);
    s.raw_gap = static_cast<std::uint16_t>(std::clamp(raw, 0.0, 65535.0));
    s.gap_m = static_cast<float>(meas.gap_m);
    if (has_current && std::isfinite(meas.current_A)) {
      s.raw_current = static_cast<std::uint16_t>(std::clamp(std::round(meas.current_A / 1e-4), 0.0, 65534.0));
      s.current_a = static_cast<float>(meas.current_A);
    } else {
      s.raw_current = 0xFFFF;
      s.current_a = std::numeric_limits<float>::quiet_NaN();
    }
    std::lock_guard lock(mu);
    s.flags = static_cast<std::uint8_t>((output_zero ? RIG_SAMPLE_OUTPUT_ZERO : 0u) |
                                        (held != target ? RIG_SAMPLE_COMMAND_CLAMPED : 0u));
    return m;
  }

  void ticker_loop() {
    if (opt.realtime_priority) {
      sched_param sp{};
      sp.sched_priority = 20;
      (void)pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    }
    std::int64_t next_heartbeat = mono_ns() + kHeartbeatNs;
    while (!stopping.load()) {
      // ---- idle: heartbeats until START
      {
        std::unique_lock lock(mu);
        if (!start_request) {
          const std::int64_t wake = std::min(next_heartbeat, next_timed_fault_ns());
          const auto wait_ns = std::max<std::int64_t>(0, std::min<std::int64_t>(wake - mono_ns(), 50'000'000));
          cv.wait_for(lock, std::chrono::nanoseconds(wait_ns), [&] { return start_request || stopping.load(); });
        }
        if (stopping.load()) break;
        if (!start_request) {
          lock.unlock();
          if (check_timed_faults()) break;
          if (mono_ns() >= next_heartbeat) {
            next_heartbeat += kHeartbeatNs;
            if (next_heartbeat < mono_ns()) next_heartbeat = mono_ns() + kHeartbeatNs;
            rig_message h{};
            h.type = RIG_MSG_HEARTBEAT;
            {
              std::lock_guard l2(mu);
              h.u.heartbeat.seq = heartbeat_seq++;
              ++stats.heartbeats_sent;
            }
            write_frame(h);
          }
          continue;
        }
        start_request = false;
        sampling = true;
        output_zero = true;
        held = target = 0.0;
        held_seq = -1;
        current_seq = -1;
        last_valid_ns = mono_ns();
        ++stats.starts;
      }
      if (muted.load()) {   // hung: take START, answer nothing
        std::lock_guard lock(mu);
        sampling = false;
        continue;
      }
      run_samples();
      next_heartbeat = mono_ns() + kHeartbeatNs;
    }
  }

  void run_samples() {
    std::int64_t deadline = mono_ns() + period_ns;   // SAMPLE 0 one period after START
    control::Measurement meas{};
    for (std::uint32_t k = 0;; ++k) {
      sleep_until_ns(deadline);
      std::int64_t now = mono_ns();
      if (stopping.load() || check_timed_faults()) return;
      if (muted.load()) {
        std::lock_guard lock(mu);
        sampling = false;
        return;
      }
      const std::int64_t late = now - deadline;
      double u = 0.0;
      bool watchdog = false;
      {
        std::unique_lock lock(mu);
        if (opt.wait_for_command_ms > 0 && k > 0 && held_seq != static_cast<std::int64_t>(k) - 1 && sampling) {
          // lockstep (tests): wait for the command answering the previous sample
          ++stats.lockstep_waits;
          cv.wait_for(lock, std::chrono::duration<double, std::milli>(opt.wait_for_command_ms), [&] {
            return held_seq == static_cast<std::int64_t>(k) - 1 || !sampling || stopping.load();
          });
        }
        if (!sampling) return;   // SAFE, a range fault, or a new START
        if (static_cast<double>(late) * 1e-9 > stats.max_tick_lateness_s)
          stats.max_tick_lateness_s = static_cast<double>(late) * 1e-9;
        if (late > period_ns / 2) ++stats.late_ticks;
        if (late > period_ns) {
          ++stats.reanchors;
          deadline = now;
        }
        if (now - last_valid_ns > static_cast<std::int64_t>(run_watchdog_ms) * 1'000'000) {
          sampling = false;
          output_zero = true;
          held = target = 0.0;
          watchdog = true;
        } else {
          if (k > 0 && held_seq != static_cast<std::int64_t>(k) - 1) ++stats.stale_ticks;
          // rate limit: keep moving toward the newest command
          if (!output_zero && opt.command_rate_max > 0 && held != target && k > 0 &&
              held_seq != static_cast<std::int64_t>(k) - 1) {
            const double step = opt.command_rate_max * Ts;
            held = std::clamp(target, held - step, held + step);
          }
          u = output_zero ? 0.0 : held;
        }
      }
      if (watchdog) {
        send_fault(RIG_FAULT_WATCHDOG, "no command for " + std::to_string(run_watchdog_ms) + " ms");
        return;
      }
      const std::int64_t step_t0 = mono_ns();
      meas = (k == 0) ? plant->start() : plant->apply(u);
      const double step_s = static_cast<double>(mono_ns() - step_t0) * 1e-9;
      {
        std::lock_guard lock(mu);
        stats.max_step_s = std::max(stats.max_step_s, step_s);
        if (step_s > 0.5 * Ts) ++stats.slow_steps;
        ++stats.ticks;
        current_seq = k;
      }
      if (opt.drop_every > 0 && (static_cast<long>(k) + 1) % opt.drop_every == 0) {
        std::lock_guard lock(mu);
        ++stats.samples_dropped;
      } else {
        if (opt.delay_ms > 0) sleep_until_ns(deadline + static_cast<std::int64_t>(opt.delay_ms * 1e6));
        const rig_message m = sample_message(meas, k, now);
        write_frame(m);
        std::lock_guard lock(mu);
        ++stats.samples_sent;
      }
      deadline += period_ns;
    }
  }
};

Emulator::Emulator(EmulatorOptions options) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.opt = std::move(options);
  EmulatorOptions& o = m.opt;
  if (o.rig_id.empty() || o.rig_id.size() > RIG_ID_LEN)
    throw std::invalid_argument("--rig-id must have 1 to 16 bytes, got '" + o.rig_id + "'");
  if (o.watchdog_ms < 1 || o.watchdog_ms > 65535)
    throw std::invalid_argument("--watchdog-ms must be in [1, 65535], got " + std::to_string(o.watchdog_ms));
  json doc;
  if (o.document) {
    doc = *o.document;
    if (!doc.is_object()) throw std::invalid_argument("the document must be a JSON object (an experiment document)");
    std::string dp;
    if (doc.contains("plant") && doc["plant"].is_object() && doc["plant"].contains("preset") &&
        doc["plant"]["preset"].is_string())
      dp = doc["plant"]["preset"].get<std::string>();
    if (!o.preset.empty() && !dp.empty() && dp != o.preset)
      throw std::invalid_argument("--preset " + o.preset + " differs from the document's plant.preset " + dp);
    if (o.preset.empty()) o.preset = dp;
  } else {
    if (o.preset.empty()) throw std::invalid_argument("--preset is required (or --document with plant.preset)");
    doc = {{"plant", {{"preset", o.preset}}},
           {"controller",
            {{"type", "open-loop"}, {"parameters", {{"profile", {{"type", "constant"}, {"value", 0.0}}}}}}},
           {"reference", {{"type", "constant"}}},
           {"duration_s", 1.0}};
  }
  if (o.seed) doc["plant"]["seed"] = *o.seed;
  m.ex = config::parse_experiment(doc, sim::parse_options());
  m.plant = sim::make_simulated_rig(m.ex);
  const control::NominalModel& model = *m.ex.plant.model;
  m.has_current = model.current_index() >= 0;
  m.Ts = m.ex.sample_time_s;
  const double us = std::round(m.Ts * 1e6);
  if (std::abs(m.Ts * 1e6 - us) > 1e-6 || us < 1)
    throw std::invalid_argument("the document's sample_time_s must be a whole number of microseconds");
  m.period_ns = static_cast<std::int64_t>(us) * 1000;

  rig_hello& h = m.hello;
  copy_fixed(h.rig_id, o.rig_id, RIG_ID_LEN);
  copy_fixed(h.preset, o.preset, RIG_ID_LEN);
  h.fw_major = 1;
  h.fw_minor = 0;
  h.fw_patch = 0;
  h.sample_period_us = static_cast<std::uint32_t>(us);
  h.command_min = static_cast<float>(o.command_min.value_or(model.input_min()));
  h.command_max = static_cast<float>(o.command_max.value_or(model.input_max()));
  if (!(h.command_min < h.command_max))
    throw std::invalid_argument("--command-min must be below --command-max");
  h.command_rate_max = static_cast<float>(o.command_rate_max);
  h.watchdog_ms = static_cast<std::uint16_t>(o.watchdog_ms);
  h.cal_gain = static_cast<float>(o.cal_gain.value_or(model.gap_max_m() / 60000.0));
  h.cal_offset = static_cast<float>(o.cal_offset.value_or(0.0));
  if (!(std::isfinite(h.cal_gain) && h.cal_gain != 0.0f)) throw std::invalid_argument("--cal-gain must be finite and non-zero");
  m.garbage_rng.seed(o.seed.value_or(m.ex.plant.seed) ^ 0x9E3779B97F4A7C15ull);

  // ---- the pseudo-terminal
  m.fd = ::posix_openpt(O_RDWR | O_NOCTTY);
  if (m.fd < 0) throw std::runtime_error(sys_error("posix_openpt"));
  char name[128];
  if (::grantpt(m.fd) != 0 || ::unlockpt(m.fd) != 0 || ::ptsname_r(m.fd, name, sizeof name) != 0) {
    const std::string e = sys_error("grantpt/unlockpt/ptsname_r");
    ::close(m.fd);
    throw std::runtime_error(e);
  }
  m.pty = name;
  termios tio{};
  if (::tcgetattr(m.fd, &tio) == 0) {
    ::cfmakeraw(&tio);
    const speed_t sp = termios_speed(o.baud);
    if (sp == 0) {
      ::close(m.fd);
      throw std::invalid_argument("--baud: unsupported rate " + std::to_string(o.baud));
    }
    ::cfsetispeed(&tio, sp);
    ::cfsetospeed(&tio, sp);
    (void)::tcsetattr(m.fd, TCSANOW, &tio);
  }
  (void)::fcntl(m.fd, F_SETFD, FD_CLOEXEC);
  const int fl = ::fcntl(m.fd, F_GETFL);
  (void)::fcntl(m.fd, F_SETFL, fl | O_NONBLOCK);
}

Emulator::~Emulator() { stop(); }

const std::string& Emulator::pty_path() const { return impl_->pty; }
const rig_hello& Emulator::hello() const { return impl_->hello; }

void Emulator::start() {
  Impl& m = *impl_;
  if (m.reader.joinable()) return;
  m.t0_ns = mono_ns();
  m.reader = std::thread([&m] { m.reader_loop(); });
  m.ticker = std::thread([&m] { m.ticker_loop(); });
}

void Emulator::stop() {
  Impl& m = *impl_;
  m.stopping = true;
  {
    std::lock_guard lock(m.mu);
    m.cv.notify_all();
  }
  if (m.ticker.joinable()) m.ticker.join();
  if (m.reader.joinable()) m.reader.join();
  std::lock_guard lock(m.write_mu);
  if (m.fd >= 0) ::close(m.fd);
  m.fd = -1;
}

bool Emulator::finished() const { return impl_->finished.load(); }

EmulatorStats Emulator::stats() const {
  std::lock_guard lock(impl_->mu);
  return impl_->stats;
}

bool Emulator::sampling() const {
  std::lock_guard lock(impl_->mu);
  return impl_->sampling;
}

double Emulator::output() const {
  std::lock_guard lock(impl_->mu);
  return impl_->output_zero ? 0.0 : impl_->held;
}

std::vector<std::uint8_t> Emulator::faults() const {
  std::lock_guard lock(impl_->mu);
  return impl_->faults;
}

std::string Emulator::status_line() const {
  const EmulatorStats s = stats();
  const auto f = faults();
  std::ostringstream os;
  os << "maglev-rig-emulator: " << s.samples_sent << " samples sent, " << s.commands_received
     << " commands received, faults: ";
  if (f.empty()) os << "none";
  for (std::size_t i = 0; i < f.size(); ++i) os << (i ? "," : "") << rig_fault_name(f[i]);
  os << "; " << s.starts << " starts, " << s.lockstep_waits << " lockstep waits, " << s.samples_dropped << " dropped, " << s.late_ticks << " late ticks (max "
     << s.max_tick_lateness_s * 1e6 << " us), " << s.stale_ticks << " stale ticks, " << s.commands_ignored
     << " commands ignored, " << s.slow_steps << " plant steps over half a period (max " << s.max_step_s * 1e6
     << " us), " << s.garbage_bursts << " garbage bursts, " << s.frames_unsent << " frames unsent";
  return os.str();
}

// ---- command line

std::string emulator_usage() {
  return "usage: maglev-rig-emulator --preset NAME [--document FILE.json] [--rig-id ID] [--watchdog-ms 50]\n"
         "         [--seed N] [--baud 115200] [--cal-gain M_PER_COUNT] [--cal-offset M] [--command-rate-max R]\n"
         "         [--command-min U] [--command-max U]\n"
         "         [--drop-every N] [--delay-ms D] [--garbage-every N] [--stop-answering-after-s S]\n"
         "         [--disconnect-after-s S] [--lockstep-ms W] [--no-realtime]\n"
         "Opens a pseudo-terminal, prints 'pty: /dev/pts/N' and behaves like the rig firmware (docs/rig.md).\n";
}

EmulatorOptions parse_emulator_arguments(int argc, const char* const* argv) {
  EmulatorOptions o;
  auto fail = [](const std::string& msg) -> void { throw std::invalid_argument(msg + "\n" + emulator_usage()); };
  auto number = [&](const std::string& flag, const char* text, double lo, double hi) {
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(text, &end);
    if (end == text || *end != '\0' || errno != 0 || !std::isfinite(v) || v < lo || v > hi) {
      std::ostringstream os;
      os << flag << ": '" << text << "' is not a number in [" << lo << ", " << hi << "]";
      fail(os.str());
    }
    return v;
  };
  auto integer = [&](const std::string& flag, const char* text, double lo, double hi) {
    const double v = number(flag, text, lo, hi);
    if (v != std::floor(v)) fail(flag + ": '" + text + "' is not a whole number");
    return v;
  };
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") throw std::invalid_argument(emulator_usage());
    if (a == "--no-realtime") {
      o.realtime_priority = false;
      continue;
    }
    if (i + 1 >= argc) fail(a.rfind("--", 0) == 0 ? a + " needs a value" : "unknown argument '" + a + "'");
    const char* v = argv[++i];
    if (a == "--preset") o.preset = v;
    else if (a == "--document") {
      std::ifstream in(v);
      if (!in) fail(std::string("--document: cannot read ") + v);
      std::stringstream ss;
      ss << in.rdbuf();
      try {
        o.document = config::parse_json_text(ss.str());
      } catch (const config::JsonTextError& e) {
        fail(std::string("--document: ") + v + " is not JSON: " + e.what());
      }
    } else if (a == "--rig-id") o.rig_id = v;
    else if (a == "--watchdog-ms") o.watchdog_ms = static_cast<int>(integer(a, v, 1, 65535));
    else if (a == "--seed") o.seed = static_cast<std::uint64_t>(integer(a, v, 0, 9007199254740992.0));
    else if (a == "--baud") o.baud = static_cast<unsigned>(integer(a, v, 1, 4000000));
    else if (a == "--cal-gain") o.cal_gain = number(a, v, -1.0, 1.0);
    else if (a == "--cal-offset") o.cal_offset = number(a, v, -1.0, 1.0);
    else if (a == "--command-rate-max") o.command_rate_max = number(a, v, 0, 1e9);
    else if (a == "--command-min") o.command_min = number(a, v, -1e6, 1e6);
    else if (a == "--command-max") o.command_max = number(a, v, -1e6, 1e6);
    else if (a == "--drop-every") o.drop_every = static_cast<long>(integer(a, v, 1, 1e12));
    else if (a == "--delay-ms") o.delay_ms = number(a, v, 0, 10000);
    else if (a == "--garbage-every") o.garbage_every = static_cast<long>(integer(a, v, 1, 1e12));
    else if (a == "--stop-answering-after-s") o.stop_answering_after_s = number(a, v, 0, 1e7);
    else if (a == "--disconnect-after-s") o.disconnect_after_s = number(a, v, 0, 1e7);
    else if (a == "--lockstep-ms") o.wait_for_command_ms = number(a, v, 0, 1000);
    else fail("unknown option '" + a + "'");
  }
  if (o.preset.empty() && !o.document) fail("--preset is required (or --document with plant.preset)");
  return o;
}

}  // namespace maglev::rig
