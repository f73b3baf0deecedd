// proxy_request and the WebSocket relay of proxy_stream (session_proxy.h).
#include "session_proxy.h"

#include "maglev/config/json_text.h"

#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include <cstdio>

namespace maglev::server {

namespace beast = boost::beast;
namespace net = boost::asio;
namespace websocket = beast::websocket;
using tcp = net::ip::tcp;

namespace {

constexpr std::size_t kMaxProxiedBody = 64u << 20;   // a session's answers are small JSON

std::string forwarded_for(const Request& req, const std::string& client_address) {
  if (auto it = req.find("X-Forwarded-For"); it != req.end() && !it->value().empty())
    return std::string(it->value()) + ", " + client_address;
  return client_address;
}

std::string holder(const InternalAddress& to) { return to.host + ":" + std::to_string(to.port); }

Response unreachable(const Request& req, const InternalAddress& to, const std::string& why) {
  Response res{http::status::service_unavailable, req.version()};
  res.set(http::field::content_type, "application/json");
  res.set(http::field::retry_after, "5");
  res.body() = config::safe_dump({{"error", "the lab server holding this session (" + holder(to) +
                                                ") cannot be reached: " + config::excerpt(why, 200) + "; try again"},
                                  {"status", 503}});
  res.keep_alive(req.keep_alive());
  res.prepare_payload();
  return res;
}

}  // namespace

Response proxy_request(const Request& req, const InternalAddress& to, const std::string& client_address,
                       std::chrono::seconds timeout) {
  // Asynchronous calls on a private io_context run for at most the timeout: a holder that is
  // frozen or cut off costs this handler thread `timeout`, never more.
  net::io_context ioc;
  tcp::resolver resolver(ioc);
  beast::tcp_stream stream(ioc);
  Request forwarded = req;
  forwarded.set(kHopHeader, "1");
  forwarded.set("X-Forwarded-For", forwarded_for(req, client_address));
  forwarded.keep_alive(false);
  forwarded.prepare_payload();
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(kMaxProxiedBody);
  std::string failure = "timed out";
  bool answered = false;
  resolver.async_resolve(to.host, std::to_string(to.port), [&](beast::error_code ec, tcp::resolver::results_type r) {
    if (ec) return void(failure = ec.message());
    stream.expires_after(timeout);
    stream.async_connect(r, [&](beast::error_code ec2, const tcp::endpoint&) {
      if (ec2) return void(failure = ec2.message());
      http::async_write(stream, forwarded, [&](beast::error_code ec3, std::size_t) {
        if (ec3) return void(failure = ec3.message());
        http::async_read(stream, buffer, parser, [&](beast::error_code ec4, std::size_t) {
          if (ec4) return void(failure = ec4.message());
          answered = true;
        });
      });
    });
  });
  ioc.run_for(timeout + std::chrono::seconds(1));
  if (!answered) return unreachable(req, to, failure);
  Response res = parser.release();
  res.keep_alive(req.keep_alive());
  res.prepare_payload();
  beast::error_code ignored;
  stream.socket().shutdown(tcp::socket::shutdown_both, ignored);
  return res;
}

namespace {

class StreamProxy : public std::enable_shared_from_this<StreamProxy> {
 public:
  StreamProxy(tcp::socket client, Request upgrade, InternalAddress to, std::string client_address, App& app,
              net::io_context& handlers, double lease_s)
      : down_(std::move(client)), up_(down_.get_executor()), upgrade_(std::move(upgrade)),
        to_(std::move(to)), client_address_(std::move(client_address)), app_(app), handlers_(handlers),
        lease_s_(lease_s), timer_(down_.get_executor()) {}

  void run() {
    auto self = shared_from_this();
    resolver_.emplace(up_.get_executor());
    resolver_->async_resolve(to_.host, std::to_string(to_.port), [self](beast::error_code ec, tcp::resolver::results_type r) {
      if (ec) return self->holder_lost("cannot resolve it");
      beast::get_lowest_layer(self->up_).expires_after(std::chrono::seconds(5));
      beast::get_lowest_layer(self->up_).async_connect(r, [self](beast::error_code ec2, const tcp::endpoint&) {
        if (ec2) return self->holder_lost(ec2.message());
        self->handshake();
      });
    });
  }

 private:
  void handshake() {
    beast::get_lowest_layer(up_).expires_never();
    // Frames go on as they come, on both sides (as WebSocketSession's own socket): Nagle would
    // hold a frame for the previous one's acknowledgement.
    beast::error_code ignored;
    beast::get_lowest_layer(up_).socket().set_option(tcp::no_delay(true), ignored);
    beast::get_lowest_layer(down_).socket().set_option(tcp::no_delay(true), ignored);
    // A holder that freezes or is cut off: pinged after half the idle time, lost after it.
    auto timeouts = websocket::stream_base::timeout::suggested(beast::role_type::client);
    timeouts.idle_timeout = std::chrono::seconds(10);
    timeouts.keep_alive_pings = true;
    up_.set_option(timeouts);
    up_.read_message_max(16u << 20);
    // The client's credentials and origin go along: the holder checks them itself.
    up_.set_option(websocket::stream_base::decorator([this](websocket::request_type& r) {
      for (const auto field : {http::field::cookie, http::field::authorization, http::field::origin, http::field::user_agent})
        if (auto it = upgrade_.find(field); it != upgrade_.end()) r.set(field, it->value());
      r.set(kHopHeader, "1");
      r.set("X-Forwarded-For", forwarded_for(upgrade_, client_address_));
    }));
    const std::string host(upgrade_[http::field::host]);
    const std::string target(upgrade_.target());
    up_.async_handshake(up_response_, host.empty() ? holder(to_) : host, target,
                        [self = shared_from_this()](beast::error_code ec) {
                          if (ec == websocket::error::upgrade_declined) return self->relay_refusal();
                          if (ec) return self->holder_lost(ec.message());
                          self->accept();
                        });
  }

  // The holder refused the stream (401, 404, 429, ...): the client gets that answer.
  void relay_refusal() {
    auto res = std::make_shared<Response>(up_response_.result(), upgrade_.version());
    for (const auto& h : up_response_)
      if (h.name() != http::field::connection && h.name() != http::field::content_length) res->set(h.name_string(), h.value());
    res->body() = up_response_.body();
    res->keep_alive(false);
    res->prepare_payload();
    auto self = shared_from_this();
    http::async_write(beast::get_lowest_layer(down_), *res, [self, res](beast::error_code, std::size_t) {
      beast::error_code ignored;
      beast::get_lowest_layer(self->down_).socket().shutdown(tcp::socket::shutdown_both, ignored);
    });
  }

  void accept(std::function<void()> then = nullptr) {
    beast::error_code ignored;
    beast::get_lowest_layer(down_).socket().set_option(tcp::no_delay(true), ignored);
    down_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    down_.read_message_max(static_cast<std::size_t>(app_.options().max_ws_message_bytes));
    down_.async_accept(upgrade_, [self = shared_from_this(), then](beast::error_code ec) {
      if (ec) return self->close_up();
      self->accepted_ = true;
      if (then) return then();
      self->read_down();
      self->read_up();
    });
  }

  // viewer -> holder
  void read_down() {
    down_.async_read(down_buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) return self->close_up();   // the viewer went away
      if (self->lost_) {   // nobody to pass it to: dropped
        self->down_buffer_.consume(self->down_buffer_.size());
        return self->read_down();
      }
      self->up_.text(self->down_.got_text());
      self->up_.async_write(self->down_buffer_.data(), [self](beast::error_code ec2, std::size_t) {
        self->down_buffer_.consume(self->down_buffer_.size());
        if (ec2) return;   // the holder's side handles its own loss
        self->read_down();
      });
    });
  }

  // holder -> viewer
  void read_up() {
    up_.async_read(up_buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec == websocket::error::closed) {   // the session ended: the viewer is closed the same way
        self->done_ = true;
        return self->down_.async_close(self->up_.reason(), [self](beast::error_code) {});
      }
      if (ec) return self->holder_lost(ec.message());
      self->down_.text(self->up_.got_text());
      self->down_.async_write(self->up_buffer_.data(), [self](beast::error_code ec2, std::size_t) {
        self->up_buffer_.consume(self->up_buffer_.size());
        if (ec2) return self->close_up();
        self->read_up();
      });
    });
  }

  void close_up() {
    done_ = true;
    beast::error_code ignored;
    beast::get_lowest_layer(up_).socket().close(ignored);
    timer_.cancel();
  }

  // The holder stopped answering (it died, or its link to this server broke): the viewer waits
  // here for the run's end, which the server that reaps the holder stores.
  void holder_lost(const std::string& why) {
    if (lost_ || done_) return;
    lost_ = true;
    lost_reason_ = why;
    beast::error_code ignored;
    beast::get_lowest_layer(up_).socket().close(ignored);
    deadline_ = std::chrono::steady_clock::now() +
                std::chrono::milliseconds(static_cast<std::int64_t>((2.0 * lease_s_ + 10.0) * 1000.0));
    auto self = shared_from_this();
    if (!accepted_) return accept([self] {
        self->read_down();
        self->poll();
      });
    poll();
  }

  void poll() {
    auto self = shared_from_this();
    net::post(handlers_, [self] {
      auto text = self->app_.ended_stream(self->upgrade_, RequestContext{self->client_address_});
      net::post(self->down_.get_executor(), [self, text = std::move(text)] { self->polled(text); });
    });
  }

  void polled(const std::optional<std::string>& event) {
    if (done_) return;
    if (event) {
      auto message = std::make_shared<std::string>(*event);
      down_.text(true);
      down_.async_write(net::buffer(*message), [self = shared_from_this(), message](beast::error_code ec, std::size_t) {
        self->done_ = true;
        if (ec) return;
        self->down_.async_close(websocket::close_code::normal, [self](beast::error_code) {});
      });
      return;
    }
    if (std::chrono::steady_clock::now() >= deadline_) {
      done_ = true;
      websocket::close_reason reason(websocket::close_code::try_again_later,
                                     config::excerpt("the lab server holding the session cannot be reached: " + lost_reason_, 100));
      down_.async_close(reason, [self = shared_from_this()](beast::error_code) {});
      return;
    }
    timer_.expires_after(std::chrono::milliseconds(500));
    timer_.async_wait([self = shared_from_this()](beast::error_code ec) {
      if (!ec && !self->done_) self->poll();
    });
  }

  websocket::stream<beast::tcp_stream> down_;
  websocket::stream<beast::tcp_stream> up_;
  std::optional<tcp::resolver> resolver_;
  Request upgrade_;
  InternalAddress to_;
  std::string client_address_;
  App& app_;
  net::io_context& handlers_;
  double lease_s_;
  websocket::response_type up_response_;
  beast::flat_buffer down_buffer_, up_buffer_;
  net::steady_timer timer_;
  bool accepted_ = false, lost_ = false, done_ = false;
  std::string lost_reason_;
  std::chrono::steady_clock::time_point deadline_{};
};

}  // namespace

void proxy_stream(tcp::socket client, Request upgrade, const InternalAddress& to, const std::string& peer, App& app,
                  net::io_context& handlers, double lease_s) {
  std::make_shared<StreamProxy>(std::move(client), std::move(upgrade), to, peer, app, handlers, lease_s)->run();
}

void send_ended_stream(tcp::socket client, Request upgrade, const std::string& event, App& app) {
  struct Ended : std::enable_shared_from_this<Ended> {
    Ended(tcp::socket s, Request r, std::string e) : ws(std::move(s)), req(std::move(r)), text(std::move(e)) {}
    websocket::stream<beast::tcp_stream> ws;
    Request req;
    std::string text;
  };
  auto e = std::make_shared<Ended>(std::move(client), std::move(upgrade), event);
  e->ws.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
  e->ws.read_message_max(static_cast<std::size_t>(app.options().max_ws_message_bytes));
  e->ws.async_accept(e->req, [e](beast::error_code ec) {
    if (ec) return;
    e->ws.text(true);
    e->ws.async_write(net::buffer(e->text), [e](beast::error_code ec2, std::size_t) {
      if (!ec2) e->ws.async_close(websocket::close_code::normal, [e](beast::error_code) {});
    });
  });
}

}  // namespace maglev::server
