// The serial transport (serial_link.h).
#include "maglev/rig/serial_link.h"
#include "maglev/rig/termios_speed.h"

#include <boost/asio/io_context.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/serial_port.hpp>
#include <boost/system/error_code.hpp>

#include <algorithm>
#include <array>
#include <cerrno>
#include <condition_variable>
#include <cstring>
#include <deque>
#include <mutex>
#include <thread>
#include <vector>

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <termios.h>
#include <unistd.h>

namespace maglev::rig {

namespace asio = boost::asio;

namespace {
constexpr std::size_t kQueueCapacity = 4096;


}  // namespace

bool set_realtime_priority(int priority) {
  sched_param sp{};
  sp.sched_priority = std::clamp(priority, 1, 99);
  return pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) == 0;
}

struct SerialLink::Impl {
  std::string device;
  asio::io_context io;
  asio::serial_port port{io};
  int fd = -1;
  std::thread reader;
  std::array<std::uint8_t, 1024> buf{};
  rig_decoder decoder{};

  mutable std::mutex mu;              // queue, counters, state, handlers
  std::condition_variable cv;
  std::deque<ReceivedMessage> queue;
  LinkCounters counters{};
  bool connected = true;
  std::string reason;
  std::function<void(const ReceivedMessage&)> handler;
  std::function<void(const std::string&)> on_disconnect;

  std::mutex write_mu;

  void start_read() {
    port.async_read_some(asio::buffer(buf), [this](const boost::system::error_code& ec, std::size_t n) {
      on_read(ec, n);
    });
  }

  void on_read(const boost::system::error_code& ec, std::size_t n) {
    if (n > 0) {
      std::unique_lock lock(mu, std::defer_lock);
      for (std::size_t i = 0; i < n; ++i) {
        rig_message m{};
        if (rig_decoder_feed(&decoder, buf[i], &m) == RIG_DECODE_MESSAGE) {
          ReceivedMessage r{m, Clock::now()};
          lock.lock();
          if (handler) {
            auto h = handler;
            lock.unlock();
            h(r);
          } else {
            if (queue.size() >= kQueueCapacity) {
              queue.pop_front();
              ++counters.queue_overflows;
            }
            queue.push_back(r);
            lock.unlock();
            cv.notify_one();
          }
        }
      }
      lock.lock();
      counters.bytes_received += n;
      counters.frames_ok = decoder.stats.frames_ok;
      counters.crc_errors = decoder.stats.crc_errors;
      counters.framing_errors = decoder.stats.framing_errors;
      counters.version_errors = decoder.stats.version_errors;
      counters.unknown_types = decoder.stats.unknown_types;
      counters.bytes_discarded = decoder.stats.bytes_discarded;
    }
    if (ec) {
      std::string why;
      if (ec == asio::error::operation_aborted) why = "closed by the server";
      else if (ec == asio::error::eof) why = "end of file on " + device + " (the other side closed it)";
      else why = "read error on " + device + ": " + ec.message();
      disconnect(why);
      return;
    }
    if (n == 0) {
      disconnect("end of file on " + device + " (the other side closed it)");
      return;
    }
    start_read();
  }

  void disconnect(const std::string& why) {
    std::function<void(const std::string&)> h;
    {
      std::lock_guard lock(mu);
      if (!connected) return;
      connected = false;
      reason = why;
      h = on_disconnect;
    }
    cv.notify_all();
    if (h) h(why);
  }
};

SerialLink::SerialLink(const std::string& device, unsigned baud) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  m.device = device;
  rig_decoder_init(&m.decoder);
  const speed_t speed = termios_speed(baud);
  if (speed == 0) throw LinkError("cannot open serial device " + device + ": unsupported baud rate " + std::to_string(baud));
  boost::system::error_code ec;
  m.port.open(device, ec);
  if (ec) throw LinkError("cannot open serial device " + device + ": " + ec.message());
  m.fd = m.port.native_handle();
  (void)::fcntl(m.fd, F_SETFD, FD_CLOEXEC);   // children the server spawns do not hold the rig open
  termios tio{};
  if (::tcgetattr(m.fd, &tio) != 0) {
    const std::string why = std::strerror(errno);
    m.port.close(ec);
    throw LinkError("cannot configure serial device " + device + " (not a terminal?): " + why);
  }
  ::cfmakeraw(&tio);
  tio.c_cflag |= CLOCAL | CREAD;
  tio.c_cflag &= ~static_cast<tcflag_t>(CRTSCTS | CSTOPB);
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 1;
  tio.c_cc[VTIME] = 0;
  ::cfsetispeed(&tio, speed);
  ::cfsetospeed(&tio, speed);
  if (::tcsetattr(m.fd, TCSANOW, &tio) != 0) {
    const std::string why = std::strerror(errno);
    m.port.close(ec);
    throw LinkError("cannot configure serial device " + device + ": " + why);
  }
  m.start_read();
  m.reader = std::thread([&m] {
    (void)set_realtime_priority(10);
    for (;;) {
      try {
        m.io.run();
        break;
      } catch (const std::exception& e) {
        m.disconnect(std::string("reader failed: ") + e.what());
        break;
      }
    }
  });
}

SerialLink::~SerialLink() { close(); }

const std::string& SerialLink::device() const { return impl_->device; }

void SerialLink::close() {
  Impl& m = *impl_;
  if (!m.reader.joinable()) return;
  asio::post(m.io, [&m] {
    boost::system::error_code ec;
    m.port.cancel(ec);
    m.port.close(ec);
  });
  m.reader.join();
  m.disconnect("closed by the server");
  boost::system::error_code ec;
  m.port.close(ec);
}

void SerialLink::send(const rig_message& message) {
  Impl& m = *impl_;
  std::uint8_t frame[RIG_MAX_FRAME];
  const std::size_t len = rig_encode(&message, frame, sizeof frame);
  if (len == 0) throw LinkError("cannot encode a message of type " + std::to_string(message.type));
  {
    std::lock_guard lock(m.mu);
    if (!m.connected) throw LinkError("rig link " + m.device + " is disconnected: " + m.reason);
  }
  std::lock_guard wlock(m.write_mu);
  std::size_t done = 0;
  const auto deadline = Clock::now() + std::chrono::milliseconds(100);
  while (done < len) {
    const ssize_t w = ::write(m.fd, frame + done, len - done);
    if (w > 0) {
      done += static_cast<std::size_t>(w);
      continue;
    }
    if (w < 0 && errno == EINTR) continue;
    if (w < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now()).count();
      if (left <= 0) throw LinkError("write to " + m.device + " timed out (the device does not take data)");
      pollfd p{m.fd, POLLOUT, 0};
      (void)::poll(&p, 1, static_cast<int>(left));
      continue;
    }
    const std::string why = w < 0 ? std::strerror(errno) : "wrote nothing";
    m.disconnect("write error on " + m.device + ": " + why);
    throw LinkError("write to " + m.device + " failed: " + why);
  }
  std::lock_guard lock(m.mu);
  ++m.counters.frames_sent;
  m.counters.bytes_sent += len;
}

WaitResult SerialLink::wait_message(Clock::duration timeout) { return wait_message_until(Clock::now() + timeout); }

WaitResult SerialLink::wait_message_until(Clock::time_point deadline) {
  Impl& m = *impl_;
  std::unique_lock lock(m.mu);
  m.cv.wait_until(lock, deadline, [&m] { return !m.queue.empty() || !m.connected; });
  WaitResult r;
  if (!m.queue.empty()) {
    r.status = WaitStatus::message;
    r.received = m.queue.front();
    m.queue.pop_front();
  } else if (!m.connected) {
    r.status = WaitStatus::disconnected;
  } else {
    r.status = WaitStatus::timeout;
  }
  return r;
}

std::size_t SerialLink::clear_queue() {
  std::lock_guard lock(impl_->mu);
  const std::size_t n = impl_->queue.size();
  impl_->queue.clear();
  return n;
}

void SerialLink::set_message_handler(std::function<void(const ReceivedMessage&)> handler) {
  std::lock_guard lock(impl_->mu);
  impl_->handler = std::move(handler);
}

void SerialLink::set_disconnect_handler(std::function<void(const std::string&)> handler) {
  std::lock_guard lock(impl_->mu);
  impl_->on_disconnect = std::move(handler);
}

bool SerialLink::connected() const {
  std::lock_guard lock(impl_->mu);
  return impl_->connected;
}

std::string SerialLink::disconnect_reason() const {
  std::lock_guard lock(impl_->mu);
  return impl_->reason;
}

LinkCounters SerialLink::counters() const {
  std::lock_guard lock(impl_->mu);
  return impl_->counters;
}

}  // namespace maglev::rig
