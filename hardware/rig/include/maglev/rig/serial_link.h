// The serial transport to one rig: a Boost.Asio serial_port on a device path (a USB serial
// adapter, or the pseudo-terminal of maglev-rig-emulator), raw 8N1 at a baud rate.
//
// A reader thread (running the link's own io_context, at SCHED_FIFO 10 where allowed) reads whatever arrives, feeds it byte by
// byte to the protocol's rig_decoder (which resynchronizes at the next 0x00 after garbage) and
// delivers each decoded message, stamped with the steady_clock time at which its frame's last
// byte was decoded, either to a queue that wait_message() pops or to a handler set with
// set_message_handler(). send() encodes and writes one frame from the calling thread (a
// write(2) on the descriptor under a mutex; no hop through the reader thread, for latency).
//
// End of file or an I/O error on the device (EIO on a pty whose emulator closed it, a USB
// adapter unplugged) marks the link disconnected: wait_message() returns
// WaitStatus::disconnected at once from then on, send() throws LinkError, and
// disconnect_reason() says what happened. A link is not reopened; make a new one.
#pragma once

#include "rig_protocol.h"

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>

namespace maglev::rig {

using Clock = std::chrono::steady_clock;

// Opening a device that does not exist or cannot be configured, a write that fails, a send on
// a disconnected link. The message names the device and the system's reason.
class LinkError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ReceivedMessage {
  rig_message message{};
  Clock::time_point arrival{};   // when the frame's last byte was decoded
};

// Counters of the link (they only grow).
struct LinkCounters {
  std::uint64_t bytes_received = 0;
  std::uint64_t frames_ok = 0;         // decoded messages
  std::uint64_t crc_errors = 0;
  std::uint64_t framing_errors = 0;    // bad COBS, too long/short, wrong length for the type
  std::uint64_t version_errors = 0;
  std::uint64_t unknown_types = 0;
  std::uint64_t bytes_discarded = 0;   // bytes of dropped frames
  std::uint64_t frames_sent = 0;
  std::uint64_t bytes_sent = 0;
  std::uint64_t queue_overflows = 0;   // messages dropped because the queue was full (oldest first)
};

enum class WaitStatus { message, timeout, disconnected };

struct WaitResult {
  WaitStatus status = WaitStatus::timeout;
  ReceivedMessage received{};   // valid when status == message
};

// Gives the calling thread a real-time priority (SCHED_FIFO at `priority`, 1–99) where the
// system allows it; returns false (and changes nothing) where it does not. A thread that drives
// a RigPlant should call it: the link's reader thread already runs at SCHED_FIFO 10 when it may,
// and a driver thread at the normal policy then waits behind any busy process for every sample.
bool set_realtime_priority(int priority = 10);

class SerialLink {
 public:
  // Opens `device` at `baud` (raw mode, 8N1, no flow control) and starts the reader thread.
  // Throws LinkError ("cannot open serial device /dev/ttyACM9: No such file or directory").
  SerialLink(const std::string& device, unsigned baud = 115200);
  // Stops the reader thread and closes the device.
  ~SerialLink();
  SerialLink(const SerialLink&) = delete;
  SerialLink& operator=(const SerialLink&) = delete;

  const std::string& device() const;

  // Encodes one message and writes the whole frame. Thread-safe. Throws LinkError when the
  // link is disconnected, the message cannot be encoded or the write fails (a write that
  // cannot proceed within 100 ms fails too).
  void send(const rig_message& message);

  // Blocks until a message is queued (returns the oldest), the link is disconnected (queued
  // messages are still returned first), or `timeout` passes. Not for use with a handler.
  WaitResult wait_message(Clock::duration timeout);
  // The same with an absolute deadline.
  WaitResult wait_message_until(Clock::time_point deadline);
  // Drops every queued message (e.g. heartbeats before a run); returns how many.
  std::size_t clear_queue();

  // Delivers messages to `handler` on the reader thread instead of the queue (an empty
  // function goes back to the queue). The handler must be quick (it holds up the reader); it
  // may call send(). Set it before messages are expected.
  void set_message_handler(std::function<void(const ReceivedMessage&)> handler);
  // Called once, on the reader thread, when the link is found disconnected.
  void set_disconnect_handler(std::function<void(const std::string& reason)> handler);

  bool connected() const;
  // "" while connected; e.g. "end of file on /dev/pts/3 (the other side closed it)".
  std::string disconnect_reason() const;
  LinkCounters counters() const;

  // Stops the reader and closes the device now (the destructor does it too). The link then
  // reports disconnected with the reason "closed by the server".
  void close();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace maglev::rig
