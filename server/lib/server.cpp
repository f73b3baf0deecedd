// Listener, HTTP session and WebSocket session on Boost.Beast (see server.h).
#include "maglev/server/server.h"
#include "maglev/server/frame_codec.h"
#include "maglev/server/wall_clock.h"

#include "thread_name.h"

#include "maglev/config/json_text.h"

#include "maglev/server/cluster.h"
#include "session_proxy.h"
#include "maglev/server/rig_manager.h"

#include "maglev/server/grading_jobs.h"
#include "maglev/server/score_outbox.h"
#include "maglev/server/station_link.h"
#include "maglev/control/version.h"
#include "maglev/server/wall_clock.h"

#include <boost/asio/signal_set.hpp>
#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <sys/resource.h>

#include <array>
#include <cstring>
#include <deque>
#include <filesystem>
#include <optional>
#include <thread>
#include <vector>

namespace maglev::server {

namespace beast = boost::beast;
namespace net = boost::asio;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

namespace {

// ---------------------------------------------------------------- rig station link
// One station's link (docs/rig-station.md): the hello within kHelloWithin (its protocol must be
// this server's), then a ping every kPingEvery whose pong gives the link's round-trip time.
// Messages after the hello go to the RigManager (its rigs' state) and its StationHub (its runs'
// uploads); what the server sends the station is queued here, in order, bounded. The registry
// shows the station online until the link ends, however it ends.
class StationSocket : public std::enable_shared_from_this<StationSocket> {
 public:
  static constexpr auto kHelloWithin = std::chrono::seconds(10);
  static constexpr auto kPingEvery = std::chrono::seconds(5);
  // Messages queued for the station (acks, starts, changes, stops); past it the link is ended.
  static constexpr std::size_t kMaxQueued = 8192;

  // `handlers`: where the link's database work runs (taking the station's link may wait for
  // the database's write lock), never on this network thread.
  StationSocket(tcp::socket&& socket, App& app, net::io_context& handlers, std::int64_t station_id, std::shared_ptr<void> ticket)
      : ws_(std::move(socket)), timer_(ws_.get_executor()), app_(app), handlers_(handlers), id_(station_id),
        ticket_(std::move(ticket)) {}

  void run(Request req) {
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true), ec);
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::server);
    // A station silent for 20 s (not even a pong) is gone. keep_alive_pings: without them Beast
    // (1.81) ends the link 20 s after the handshake whatever it read (boostorg/beast#2716).
    timeouts.idle_timeout = std::chrono::seconds(20);
    timeouts.keep_alive_pings = true;
    ws_.set_option(timeouts);
    ws_.read_message_max(kMaxStationMessageBytes);
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "maglev-lab"); }));
    ws_.control_callback([this](websocket::frame_type kind, beast::string_view payload) {
      if (kind != websocket::frame_type::pong || !serial_) return;
      const auto sent = std::strtoll(std::string(payload).c_str(), nullptr, 10);
      const auto now = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
      if (sent > 0 && now >= sent) app_.station_links().round_trip(id_, serial_, static_cast<double>(now - sent) / 1000.0);
    });
    ws_.async_accept(req, beast::bind_front_handler(&StationSocket::on_accept, shared_from_this()));
  }

 private:
  void on_accept(beast::error_code ec) {
    if (ec) return;
    timer_.expires_after(kHelloWithin);
    timer_.async_wait([self = shared_from_this()](beast::error_code e) {
      if (!e && !self->hello_taken_) self->refuse("no hello within 10 s");
    });
    ws_.async_read(buffer_, beast::bind_front_handler(&StationSocket::on_hello, shared_from_this()));
  }

  void on_hello(beast::error_code ec, std::size_t) {
    timer_.cancel();
    hello_taken_ = true;   // the timer's completion may be queued already: it must not refuse now
    if (ec || closed_) return;   // gone, or refused meanwhile (no hello within the time)
    const std::string text = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    StationHello hello;
    try {
      hello = parse_station_hello(text);
    } catch (const std::exception& e) {
      return refuse(std::string("the hello is refused: ") + e.what());
    }
    if (hello.protocol != kStationProtocol)
      return refuse("this station speaks station protocol " + std::to_string(hello.protocol) + " (maglev-lab " + hello.software +
                    "); this server speaks protocol " + std::to_string(kStationProtocol) + " (maglev-lab " +
                    software_version() + "): update one of them");
    // One server holds a station's link at a time (docs/scale-out.md): taken in the database on
    // a handler thread, then the link goes on here.
    net::post(handlers_, [self = shared_from_this(), hello = std::move(hello)]() mutable {
      std::optional<std::string> holder;
      std::uint64_t claim = 0;
      std::string failed, name;
      try {
        holder = self->app_.claim_station_link(self->id_, &claim);
        if (!holder) self->app_.station_seen(self->id_, station_hello_text(hello));
        name = self->app_.station_name(self->id_);
        // Its rigs are addressed rig@name: without the name they would pass for own rigs.
        if (name.empty()) failed = "the station's name could not be read from the database";
      } catch (const std::exception& e) {
        failed = config::excerpt(e.what(), 300);
      }
      net::post(self->ws_.get_executor(), [self, hello = std::move(hello), holder, claim, failed, name]() mutable {
        self->on_claimed(std::move(hello), holder, claim, failed, name);
      });
    });
  }

  void on_claimed(StationHello hello, const std::optional<std::string>& holder, std::uint64_t claim, const std::string& failed,
                  const std::string& name) {
    if (!holder && claim != 0) {
      claimed_ = true;
      claim_ = claim;
    }
    if (closed_) return release_link();   // gone meanwhile
    if (!failed.empty()) return refuse("the lab server cannot take the link now (" + failed + "); the station tries again", true);
    if (holder)
      return refuse("this station's link is held by server " + *holder +
                        " of this lab (its lease still runs): this link is refused; the station tries again",
                    true);
    std::weak_ptr<StationSocket> weak = shared_from_this();
    const StationHello kept = hello;
    serial_ = app_.station_links().connected(id_, std::move(hello), unix_ms(), [weak](const std::string& why) {
      if (auto self = weak.lock()) net::post(self->ws_.get_executor(), [self, why] { self->refuse(why); });
    });
    queue(station_welcome_text(software_version()));
    if (auto* rigs = app_.rigs())
      rigs->station_connected(id_, name, kept, serial_, [weak](std::string message) {
        if (auto self = weak.lock())
          net::post(self->ws_.get_executor(), [self, t = std::move(message)]() mutable { self->queue(std::move(t)); });
      });
    do_read();
    ping();
  }

  void ping() {
    timer_.expires_after(kPingEvery);
    timer_.async_wait([self = shared_from_this()](beast::error_code e) {
      if (e || self->closed_) return;
      // revoked meanwhile (also from another process: maglev-lab stations revoke)
      if (!self->app_.station_live(self->id_)) return self->refuse("the station's token was revoked");
      const auto now = std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
      const std::string payload = std::to_string(now);
      self->ws_.async_ping(websocket::ping_data(payload.c_str()), [self](beast::error_code e2) {
        if (!e2) self->ping();
      });
    });
  }

  void do_read() {
    ws_.async_read(buffer_, beast::bind_front_handler(&StationSocket::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec) {
      buffer_.consume(buffer_.size());
      return gone(ec == websocket::error::closed ? "the station closed the link" : "the link was lost: " + ec.message());
    }
    const std::string text = beast::buffers_to_string(buffer_.data());
    buffer_.consume(buffer_.size());
    if (closed_) return;
    if (!ws_.got_text()) return refuse("the station sent a binary message: its messages are JSON text");
    if (auto* rigs = app_.rigs()) {
      std::string why;
      try {
        why = rigs->station_message(id_, serial_, text);
      } catch (const std::exception& e) {
        why = std::string("internal error: ") + config::excerpt(e.what(), 200);
      }
      if (!why.empty()) return refuse(why);
    }
    do_read();
  }

  // What the server sends the station, in order, one write at a time.
  void queue(std::string text) {
    if (closed_) return;
    if (out_.size() >= kMaxQueued) return refuse("the station does not read what the server sends");
    out_.push_back(std::move(text));
    if (out_.size() == 1) write_next();
  }
  void write_next() {
    ws_.text(true);
    ws_.async_write(net::buffer(out_.front()), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return;
      self->out_.pop_front();
      if (!self->out_.empty()) return self->write_next();
      if (self->closing_)
        self->ws_.async_close(websocket::close_reason(websocket::close_code::policy_error, "refused"),
                              [keep = self](beast::error_code) {});
    });
  }

  // A station the server does not take: the reason as a message it can show, then the close.
  void refuse(const std::string& why, bool retry = false) {
    if (closed_) return;
    closed_ = true;
    timer_.cancel();
    release_link();
    if (serial_) {
      app_.station_links().disconnected(id_, serial_, why, unix_ms());
      if (auto* rigs = app_.rigs()) rigs->station_gone(id_, serial_, why);
    }
    // The reason goes after what is queued, then the close (write_next).
    closing_ = true;
    out_.push_back(station_refusal_text(why, retry));
    if (out_.size() == 1) write_next();
  }

  // On a handler thread (a database write); a newer link's claim is not undone by it.
  void release_link() {
    if (claimed_) net::post(handlers_, [&app = app_, id = id_, claim = claim_] { app.release_station_link(id, claim); });
    claimed_ = false;
  }

  void gone(const std::string& why) {
    closed_ = true;
    timer_.cancel();
    release_link();
    if (serial_) {
      app_.station_links().disconnected(id_, serial_, why, unix_ms());
      if (auto* rigs = app_.rigs()) rigs->station_gone(id_, serial_, why);
    }
  }

  websocket::stream<beast::tcp_stream> ws_;
  net::steady_timer timer_;
  App& app_;
  net::io_context& handlers_;
  const std::int64_t id_;
  std::shared_ptr<void> ticket_;
  beast::flat_buffer buffer_;
  std::uint64_t serial_ = 0;   // its registry link, once the hello was taken
  bool hello_taken_ = false;   // its hello was read (the hello timer stands down)
  bool claimed_ = false;       // this server holds the station's link in the database
  std::uint64_t claim_ = 0;    // that claim's number (App::claim_station_link)
  bool closed_ = false;
  std::deque<std::string> out_;   // queued for the station; the front one is being written
  bool closing_ = false;          // refused: the link closes once out_ is written
};

// ---------------------------------------------------------------- WebSocket session
// Everything this viewer is sent (frames, events, hello, pongs) goes through one queue bounded by
// ws_queue_frames: past it a frame is dropped and counted, a text message dropped, a ping left
// unanswered, so a viewer that does not read can never make the server hold more for it.
class WebSocketSession : public Viewer, public std::enable_shared_from_this<WebSocketSession> {
 public:
  WebSocketSession(tcp::socket&& socket, App& app, std::shared_ptr<LabSession> session, std::shared_ptr<void> ticket)
      : ws_(std::move(socket)), app_(app), session_(std::move(session)), ticket_(std::move(ticket)),
        limit_(static_cast<std::int64_t>(app.options().ws_queue_frames)) {}

  ~WebSocketSession() override = default;

  void run(Request req) {
    {
      // Frames are small and latency matters: without TCP_NODELAY, Nagle's algorithm holds a
      // frame back until the previous one is acknowledged (tens of ms with delayed ACKs).
      beast::error_code ec;
      beast::get_lowest_layer(ws_).socket().set_option(tcp::no_delay(true), ec);
    }
    if (const int bytes = app_.options().ws_send_buffer_bytes; bytes > 0) {
      beast::error_code ec;
      beast::get_lowest_layer(ws_).socket().set_option(net::socket_base::send_buffer_size(bytes), ec);
    }
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.read_message_max(static_cast<std::uint64_t>(app_.options().max_ws_message_bytes));
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, "maglev-lab"); }));
    // Registered before the upgrade is answered: the hello says where this viewer's frames
    // start (next_sample), and every frame from there on is queued for it, even those the
    // session makes while the 101 is on its way.
    auto hello = session_->add_viewer(weak_from_this());
    ++queued_;
    queue_.push_back({std::make_shared<const std::string>(config::safe_dump(hello)), false});
    ws_.async_accept(req, beast::bind_front_handler(&WebSocketSession::on_accept, shared_from_this()));
  }

  bool send(std::shared_ptr<const std::string> message, bool binary) override {
    // Called from a scheduler thread: count, queue on our strand, never block.
    if (queued_.load() >= limit_) {
      if (binary) ++dropped_;
      else ++app_.metrics().ws_messages_dropped;
      return false;
    }
    ++queued_;
    net::post(ws_.get_executor(), [self = shared_from_this(), message, binary] { self->on_send(message, binary); });
    return true;
  }

  void finish() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] {
      self->finishing_ = true;
      if (self->accepted_ && self->queue_.empty()) self->close();
    });
  }

 private:
  void on_accept(beast::error_code ec) {
    if (ec) {
      closed_ = true;
      queued_ -= static_cast<std::int64_t>(queue_.size());
      queue_.clear();
      return;
    }
    accepted_ = true;
    if (!queue_.empty()) do_write();
    else if (finishing_) close();
    do_read();
  }

  void do_read() {
    ws_.async_read(buffer_, beast::bind_front_handler(&WebSocketSession::on_read, shared_from_this()));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec) return;   // closed, timed out or too large: the session goes on without this viewer
    // Viewers only watch; control goes through the REST API. Messages are read and ignored
    // (a "ping" text is answered while the queue has room) so that the close handshake and
    // keep-alives work.
    if (ws_.got_text() && buffer_.size() == 4 && beast::buffers_to_string(buffer_.data()) == "ping") {
      if (queued_.load() < limit_) {
        ++queued_;
        on_send(std::make_shared<const std::string>("{\"type\":\"pong\"}"), false);
      } else {
        ++app_.metrics().ws_messages_dropped;
      }
    }
    buffer_.consume(buffer_.size());
    do_read();
  }

  void on_send(std::shared_ptr<const std::string> message, bool binary) {
    if (closed_) {
      --queued_;
      return;
    }
    if (binary && dropped_reported_ != dropped_.load()) {
      // this viewer's dropped-frame count into the header (frame_codec.h)
      auto copy = std::make_shared<std::string>(*message);
      const auto d = static_cast<std::uint32_t>(dropped_.load());
      set_frames_dropped(*copy, d);
      dropped_reported_ = d;
      message = copy;
    }
    queue_.push_back({std::move(message), binary});
    if (!accepted_ || queue_.size() > 1) return;
    do_write();
  }

  void do_write() {
    ws_.binary(queue_.front().binary);
    ws_.async_write(net::buffer(*queue_.front().data),
                    beast::bind_front_handler(&WebSocketSession::on_write, shared_from_this()));
  }

  void on_write(beast::error_code ec, std::size_t) {
    if (ec) {
      closed_ = true;
      queued_ -= static_cast<std::int64_t>(queue_.size());
      queue_.clear();
      return;
    }
    queue_.pop_front();
    --queued_;
    if (!queue_.empty()) do_write();
    else if (finishing_) close();
  }

  void close() {
    if (closed_) return;
    closed_ = true;
    ws_.async_close(websocket::close_code::normal, [self = shared_from_this()](beast::error_code) {});
  }

  struct Item {
    std::shared_ptr<const std::string> data;
    bool binary;
  };
  websocket::stream<beast::tcp_stream> ws_;
  App& app_;
  std::shared_ptr<LabSession> session_;
  std::shared_ptr<void> ticket_;   // counts this connection against max_connections
  const std::int64_t limit_;
  beast::flat_buffer buffer_;
  std::deque<Item> queue_;
  std::atomic<std::int64_t> queued_{0};
  std::atomic<std::int64_t> dropped_{0};
  std::int64_t dropped_reported_ = 0;
  bool accepted_ = false;
  bool finishing_ = false;
  bool closed_ = false;
};

// ---------------------------------------------------------------- HTTP session
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& socket, App& app, net::io_context& handlers, std::shared_ptr<void> ticket)
      : stream_(std::move(socket)), app_(app), handlers_(handlers), ticket_(std::move(ticket)) {
    beast::error_code ec;
    auto ep = stream_.socket().remote_endpoint(ec);
    peer_ = ec ? "unknown" : ep.address().to_string();
  }

  void run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::do_read, shared_from_this()));
  }

 private:
  void do_read() {
    parser_.emplace();
    parser_->body_limit(static_cast<std::uint64_t>(app_.options().max_body_bytes));
    parser_->header_limit(static_cast<std::uint32_t>(app_.options().max_header_bytes));
    stream_.expires_after(std::chrono::seconds(30));
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::on_read, shared_from_this()));
  }

  // An answer the network layer makes itself (the request never reached App): closes after.
  void refuse(http::status status, const std::string& message, const char* label) {
    Response res{status, 11};
    res.set(http::field::content_type, "application/json");
    res.set(http::field::server, "maglev-lab");
    app_.add_security_headers(res);
    res.body() = config::safe_dump({{"error", message}, {"status", static_cast<int>(status)}});
    res.keep_alive(false);
    res.prepare_payload();
    app_.metrics().observe_request("other", label, static_cast<int>(status), 0.0);
    send(std::move(res));
  }

  void on_read(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream) return do_close();
    if (ec == http::error::body_limit) {
      return refuse(http::status::payload_too_large,
                    "request body larger than " + std::to_string(app_.options().max_body_bytes) + " bytes (max_body_bytes)",
                    "body-limit");
    }
    if (ec == http::error::header_limit) {
      // The request line alone too long: 414; else 431. The parser has the request line once it
      // has read it whole (then the headers were too long).
      const auto target_limit = static_cast<std::size_t>(app_.options().max_target_bytes);
      const bool line_read = !parser_->get().target().empty();
      if (!line_read || parser_->get().target().size() > target_limit)
        return refuse(http::status::uri_too_long,
                      "request line longer than " + std::to_string(target_limit) + " bytes (max_target_bytes)", "header-limit");
      return refuse(http::status::request_header_fields_too_large,
                    "request headers larger than " + std::to_string(app_.options().max_header_bytes) +
                        " bytes (max_header_bytes)",
                    "header-limit");
    }
    if (ec == beast::error::timeout || ec == net::error::connection_reset || ec == net::error::eof ||
        ec == net::error::operation_aborted || ec == http::error::partial_message)
      return;   // the client went away or fell silent: nothing to answer
    if (ec) return refuse(http::status::bad_request, "malformed HTTP request: " + ec.message(), "malformed");
    Request req = parser_->release();
    if (websocket::is_upgrade(req) && app_.is_station_link(req)) {
      Response refusal;
      const auto station = app_.authorize_station(req, &refusal);
      if (!station) {
        refusal.keep_alive(false);
        app_.metrics().observe_request("GET", kStationLinkPath, static_cast<int>(refusal.result_int()), 0.0);
        return send(std::move(refusal));
      }
      stream_.expires_never();
      std::make_shared<StationSocket>(stream_.release_socket(), app_, handlers_, station, ticket_)->run(std::move(req));
      return;
    }
    // A session another live server holds: its requests and streams go there (session_proxy.h).
    if (auto to = app_.proxy_target(req)) {
      stream_.expires_never();
      if (websocket::is_upgrade(req)) {
        // Only a session's stream is a WebSocket (a rig's upgrade is answered here: 404).
        if (app_.is_session_stream(req)) {
          app_.metrics().observe_request("GET", "/api/sessions/{id}/stream (proxied)", 101, 0.0);
          proxy_stream(stream_.release_socket(), std::move(req), *to, peer_, app_, handlers_, app_.options().lease_s);
          return;
        }
      } else {
        net::post(handlers_, [self = shared_from_this(), req = std::move(req), to = *to]() mutable {
          auto answer = std::make_shared<Response>(proxy_request(req, to, self->peer_, std::chrono::seconds(30)));
          net::post(self->stream_.get_executor(), [self, answer]() mutable { self->send(std::move(*answer)); });
        });
        return;
      }
    }
    if (websocket::is_upgrade(req)) {
      Response refusal;
      auto session = app_.authorize_stream(req, RequestContext{peer_}, &refusal);
      if (!session && refusal.result() == http::status::not_found) {
        // Ended (here, or on a server since gone): the viewer learns how, and the stream closes.
        if (auto ended = app_.ended_stream(req, RequestContext{peer_})) {
          stream_.expires_never();
          send_ended_stream(stream_.release_socket(), std::move(req), *ended, app_);
          return;
        }
      }
      if (!session) {
        refusal.keep_alive(false);
        app_.metrics().observe_request("GET", "/api/sessions/{id}/stream", static_cast<int>(refusal.result_int()), 0.0);
        return send(std::move(refusal));
      }
      stream_.expires_never();
      std::make_shared<WebSocketSession>(stream_.release_socket(), app_, std::move(session), ticket_)->run(std::move(req));
      return;
    }
    // The request is answered on a handler thread, not here: a handler may hash a password
    // (argon2id, tens of milliseconds), write to SQLite or replay a run in batch, and a network
    // thread that did so would hold up the frames of every viewer it serves. The connection
    // reads its next request only after this answer is written, so nothing else touches it
    // meanwhile.
    stream_.expires_never();
    net::post(handlers_, [self = shared_from_this(), req = std::move(req)]() mutable {
      auto answer = std::make_shared<Answer>();
      try {
        *answer = self->app_.respond(req, RequestContext{self->peer_});
      } catch (...) {   // respond() does not throw; this is the last line of defence
        answer->response = Response{http::status::internal_server_error, req.version()};
        answer->response.set(http::field::content_type, "application/json");
        answer->response.body() = "{\"error\":\"internal error\",\"status\":500}";
        answer->response.keep_alive(false);
        answer->response.prepare_payload();
        answer->stream.reset();
      }
      net::post(self->stream_.get_executor(), [self, answer]() mutable {
        if (answer->stream) self->send_stream(answer);
        else self->send(std::move(answer->response));
      });
    });
  }

  void send(Response res) {
    stream_.expires_after(std::chrono::seconds(30));
    auto sp = std::make_shared<Response>(std::move(res));
    const bool close = !sp->keep_alive();
    http::async_write(stream_, *sp, [self = shared_from_this(), sp, close](beast::error_code ec, std::size_t) {
      if (ec) return;
      if (close) return self->do_close();
      self->do_read();
    });
  }

  // A streamed answer (App's BodySource): the head with chunked encoding, then each piece made on
  // a handler thread once the previous one is written, then the last chunk.
  struct Streamed {
    std::shared_ptr<Answer> answer;
    http::response<http::empty_body> head;
    std::optional<http::response_serializer<http::empty_body>> serializer;
    std::shared_ptr<std::string> piece;
  };

  void send_stream(std::shared_ptr<Answer> answer) {
    auto st = std::make_shared<Streamed>();
    st->answer = answer;
    st->head.result(answer->response.result());
    st->head.version(answer->response.version());
    for (const auto& f : answer->response) st->head.set(f.name_string(), f.value());
    st->head.keep_alive(answer->response.keep_alive());
    st->head.chunked(true);
    st->serializer.emplace(st->head);
    stream_.expires_after(std::chrono::seconds(30));
    http::async_write_header(stream_, *st->serializer, [self = shared_from_this(), st](beast::error_code ec, std::size_t) {
      if (ec) return;
      self->next_piece(st);
    });
  }

  void next_piece(std::shared_ptr<Streamed> st) {
    net::post(handlers_, [self = shared_from_this(), st] {
      auto piece = std::make_shared<std::string>();
      bool more = false, failed = false;
      try {
        more = st->answer->stream->next(*piece);
      } catch (const std::exception& e) {
        failed = true;
        std::fprintf(stderr, "maglev-lab: a streamed answer broke off: %s\n", config::excerpt(e.what(), 300).c_str());
      }
      net::post(self->stream_.get_executor(), [self, st, piece, more, failed] {
        if (failed) {   // cut off without the last chunk: the client sees an incomplete answer
          beast::error_code ignored;
          self->stream_.socket().shutdown(tcp::socket::shutdown_both, ignored);
          return;
        }
        self->stream_.expires_after(std::chrono::seconds(30));
        if (!piece->empty()) {
          st->piece = piece;
          net::async_write(self->stream_, http::make_chunk(net::buffer(*st->piece)),
                           [self, st, more](beast::error_code ec, std::size_t) {
                             if (ec) return;
                             if (more) self->next_piece(st);
                             else self->last_chunk(st);
                           });
        } else if (more) {
          self->next_piece(st);
        } else {
          self->last_chunk(st);
        }
      });
    });
  }

  void last_chunk(std::shared_ptr<Streamed> st) {
    net::async_write(stream_, http::make_chunk_last(), [self = shared_from_this(), st](beast::error_code ec, std::size_t) {
      if (ec) return;
      if (!st->head.keep_alive()) return self->do_close();
      self->do_read();
    });
  }

  void do_close() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
    // Lingering close: read and discard what the client still sends (the rest of a refused
    // body) for up to 2 s, so that closing does not reset the connection before the client has
    // read our answer.
    stream_.expires_after(std::chrono::seconds(2));
    do_drain();
  }

  void do_drain() {
    stream_.async_read_some(net::buffer(drain_), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (!ec) self->do_drain();
    });
  }

  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  App& app_;
  net::io_context& handlers_;
  std::shared_ptr<void> ticket_;   // counts this connection against max_connections
  std::string peer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::array<char, 16384> drain_{};
};

// ---------------------------------------------------------------- listener
// Accepts up to max_connections connections at once; one past it is closed at once (the
// client sees the connection end), and a failing accept (no file descriptor left) is retried
// after a pause instead of at once.
class Listener : public std::enable_shared_from_this<Listener> {
 public:
  Listener(net::io_context& ioc, tcp::endpoint endpoint, App& app, net::io_context& handlers)
      : ioc_(ioc), acceptor_(net::make_strand(ioc)), retry_(acceptor_.get_executor()), app_(app), handlers_(handlers) {
    beast::error_code ec;
    acceptor_.open(endpoint.protocol(), ec);
    if (!ec) acceptor_.set_option(net::socket_base::reuse_address(true), ec);
    if (!ec) acceptor_.bind(endpoint, ec);
    if (!ec) acceptor_.listen(net::socket_base::max_listen_connections, ec);
    if (ec)
      throw std::runtime_error("cannot listen on " + endpoint.address().to_string() + ":" +
                               std::to_string(endpoint.port()) + ": " + ec.message());
  }
  void run() { do_accept(); }
  unsigned short port() const { return acceptor_.local_endpoint().port(); }
  void close() {
    net::post(acceptor_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      self->acceptor_.close(ec);
      self->retry_.cancel();
    });
  }

 private:
  void do_accept() {
    acceptor_.async_accept(net::make_strand(ioc_), beast::bind_front_handler(&Listener::on_accept, shared_from_this()));
  }
  void on_accept(beast::error_code ec, tcp::socket socket) {
    if (ec == net::error::operation_aborted || !acceptor_.is_open()) return;
    if (ec) {
      if (!reported_) std::fprintf(stderr, "maglev-lab: accept failed (%s); retrying\n", ec.message().c_str());
      reported_ = true;
      retry_.expires_after(std::chrono::milliseconds(100));
      retry_.async_wait([self = shared_from_this()](beast::error_code e) {
        if (!e && self->acceptor_.is_open()) self->do_accept();
      });
      return;
    }
    reported_ = false;
    if (connections_->load() >= app_.options().max_connections) {
      if (refused_++ % 1000 == 0)
        std::fprintf(stderr, "maglev-lab: %d connections open (max_connections); refusing more\n", connections_->load());
      beast::error_code ignored;
      socket.close(ignored);
    } else {
      ++*connections_;
      // The ticket lives as long as the connection (HTTP, then a WebSocket): its end frees the place.
      std::shared_ptr<void> ticket(nullptr, [n = connections_](void*) { --*n; });
      std::make_shared<HttpSession>(std::move(socket), app_, handlers_, std::move(ticket))->run();
    }
    do_accept();
  }
  net::io_context& ioc_;
  tcp::acceptor acceptor_;
  net::steady_timer retry_;
  App& app_;
  net::io_context& handlers_;
  std::shared_ptr<std::atomic<int>> connections_ = std::make_shared<std::atomic<int>>(0);
  bool reported_ = false;
  std::int64_t refused_ = 0;
};

}  // namespace

struct LabServer::Impl {
  ServerOptions options;
  std::unique_ptr<Store> store;
  std::unique_ptr<ClusterMember> cluster;      // after the store: deregisters before it closes
  std::unique_ptr<GradingJobs> grading_jobs;   // after the store: stopped before it closes
  ServerMetrics metrics;
  std::unique_ptr<SessionManager> sessions;
  std::unique_ptr<RigManager> rigs;
  std::unique_ptr<App> app;
  std::unique_ptr<ScoreOutbox> scores;   // uses the app's LTI tool: stopped (in ~LabServer) before it goes
  net::io_context ioc;
  // Threads that answer HTTP requests (options.handler_threads), so that the network threads
  // only move bytes. Joined first when the server goes (see ~LabServer).
  net::io_context handlers;
  std::optional<net::executor_work_guard<net::io_context::executor_type>> handlers_work;
  std::vector<std::thread> handler_threads;
  std::shared_ptr<Listener> listener;
  std::optional<net::signal_set> signals;
};

LabServer::LabServer(const ServerOptions& options, const std::function<void(const std::string&)>& log)
    : impl_(std::make_unique<Impl>()) {
  auto& m = *impl_;
  m.options = options;
  if (m.options.server_id.empty()) m.options.server_id = generate_server_id();
  // Every connection is a file descriptor: take what the hard limit allows, and say so when it
  // is below max_connections (connections past the descriptors are then refused by accept).
  if (rlimit rl{}; getrlimit(RLIMIT_NOFILE, &rl) == 0) {
    if (rl.rlim_cur < rl.rlim_max) {
      rl.rlim_cur = rl.rlim_max;
      setrlimit(RLIMIT_NOFILE, &rl);
      getrlimit(RLIMIT_NOFILE, &rl);
    }
    const auto wanted = static_cast<rlim_t>(options.max_connections) + 256;
    if (rl.rlim_cur != RLIM_INFINITY && rl.rlim_cur < wanted)
      log("file descriptor limit " + std::to_string(rl.rlim_cur) + " is below max_connections + 256 (" +
          std::to_string(wanted) + "): raise it (ulimit -n) or lower max_connections");
  }
  if (!is_postgresql_url(options.database)) {
    const std::filesystem::path db(options.database);
    if (options.database != ":memory:" && db.has_parent_path()) std::filesystem::create_directories(db.parent_path());
  }
  m.store = open_store(options.database, options.migrations);
  // What servers no longer alive left running: on SQLite this server is the only one, so every
  // earlier one is gone; on PostgreSQL only those whose lease ran out (docs/scale-out.md).
  m.cluster = std::make_unique<ClusterMember>(*m.store, m.options, log);
  if (int n = m.cluster->recover(!is_postgresql_url(options.database)); n > 0)
    log("marked " + std::to_string(n) + " run(s) left running by an earlier stop as aborted");
  m.sessions = std::make_unique<SessionManager>(*m.store, m.options, m.metrics);
  {
    // The rigs of this machine (--rigs) and of the rig stations (docs/rig-station.md).
    std::vector<rig::RigConfig> rigs;
    if (!options.rigs.empty()) {
      try {
        rigs = rig::load_rig_config(options.rigs);
      } catch (const rig::RigConfigError& e) {
        throw std::runtime_error("rig file " + options.rigs + ": " + e.what());
      }
      log("physical rigs: " + std::to_string(rigs.size()) + " declared in " + options.rigs);
    }
    m.rigs = std::make_unique<RigManager>(std::move(rigs), *m.sessions, *m.store, options);
  }
  m.app = std::make_unique<App>(*m.store, *m.sessions, options, m.metrics);
  m.app->set_rigs(m.rigs.get());
  // Grading jobs run on their own thread; jobs a stopped server left running are queued again.
  // Scores for the LMSs go out on their own thread, from the database (score_outbox.h); each
  // stored grade queues one.
  m.scores = std::make_unique<ScoreOutbox>(*m.store, m.app->lti(), log);
  m.scores->start();
  m.app->set_score_outbox(m.scores.get());
  m.grading_jobs = std::make_unique<GradingJobs>(*m.store, 0, log);
  m.grading_jobs->set_server_id(m.options.server_id);
  m.grading_jobs->on_graded([scores = m.scores.get()](std::int64_t assignment, std::int64_t student) {
    try {
      scores->enqueue(assignment, student, unix_ms());
    } catch (const std::exception&) {
      // the grade is stored; its score is queued again by the next grade or a resend
    }
  });
  m.app->set_grading_jobs(m.grading_jobs.get());
  for (const auto& line : m.app->create_demo_accounts()) log(line);
  const auto address = net::ip::make_address(options.address);
  m.listener = std::make_shared<Listener>(m.ioc, tcp::endpoint{address, static_cast<unsigned short>(options.port)},
                                          *m.app, m.handlers);
  // Registered once its port is known: the other servers proxy to internal_url.
  {
    std::string internal = m.options.internal_url;
    if (internal.empty()) {
      const std::string host = options.address == "0.0.0.0" || options.address == "::" ? "127.0.0.1" : options.address;
      internal = "http://" + (host.find(':') != std::string::npos ? "[" + host + "]" : host) + ":" +
                 std::to_string(m.listener->port());
    }
    m.cluster->set_own_rigs(m.rigs->own_rig_ids());
    m.cluster->start(internal);
    m.app->set_cluster(m.cluster.get());
    char lease[32];
    std::snprintf(lease, sizeof lease, "%g", m.options.lease_s);
    log("server " + m.cluster->id() + " (internal address " + internal + ", lease " + lease + " s)");
  }
  m.grading_jobs->start();
  m.handlers_work.emplace(m.handlers.get_executor());
  for (int i = 0; i < options.handler_threads; ++i)
    m.handler_threads.emplace_back([&m, i] {
      name_this_thread("mlab-http-" + std::to_string(i));
      m.handlers.run();
    });
  m.listener->run();
}

LabServer::~LabServer() {
  stop();
  // Requests being answered finish; queued ones are dropped with their connections.
  impl_->handlers_work.reset();
  impl_->handlers.stop();
  for (auto& t : impl_->handler_threads) t.join();
  if (impl_->rigs) impl_->rigs->shutdown();
  impl_->sessions->shutdown();
  impl_->grading_jobs.reset();   // its listener queues scores: before the outbox goes
  if (impl_->scores) impl_->scores->stop();
  if (impl_->cluster) impl_->cluster->stop();   // the sessions ended first: then the row goes
}

unsigned short LabServer::port() const { return impl_->listener->port(); }
App& LabServer::app() { return *impl_->app; }
Store& LabServer::store() { return *impl_->store; }

void LabServer::run(bool handle_signals) {
  auto& m = *impl_;
  if (handle_signals) {
    m.signals.emplace(m.ioc, SIGINT, SIGTERM);
    m.signals->async_wait([this](beast::error_code, int) { stop(); });
  }
  std::vector<std::thread> threads;
  for (int i = 1; i < m.options.threads; ++i)
    threads.emplace_back([&m, i] {
      name_this_thread("mlab-net-" + std::to_string(i));
      m.ioc.run();
    });
  m.ioc.run();
  for (auto& t : threads) t.join();
}

void LabServer::stop() {
  auto& m = *impl_;
  if (m.listener) m.listener->close();
  m.ioc.stop();
}

}  // namespace maglev::server
