// Outgoing HTTP(S) (http_client.h).
#include "maglev/server/http_client.h"

#include "maglev/config/json_text.h"

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>
#include <boost/url/parse.hpp>
#include <boost/url/url_view.hpp>
#include <openssl/ssl.h>

#include <algorithm>
#include <cctype>
#include <optional>

namespace maglev::server {

namespace beast = boost::beast;
namespace http = beast::http;
namespace asio = boost::asio;
using tcp = asio::ip::tcp;

namespace {

struct Target {
  bool tls = false;
  std::string host, port, path;
};

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

std::optional<Target> parse_target(const std::string& url, std::string* why) {
  auto r = boost::urls::parse_absolute_uri(url);
  if (!r) {
    *why = "not an absolute URL";
    return std::nullopt;
  }
  const boost::urls::url_view u = *r;
  Target t;
  const std::string scheme = lower(std::string(u.scheme()));
  if (scheme != "https" && scheme != "http") {
    *why = "the scheme must be https";
    return std::nullopt;
  }
  t.tls = scheme == "https";
  t.host = std::string(u.encoded_host());
  if (t.host.empty()) {
    *why = "the URL has no host";
    return std::nullopt;
  }
  if (u.has_userinfo()) {
    *why = "the URL carries user information";
    return std::nullopt;
  }
  t.port = u.has_port() ? std::string(u.port()) : (t.tls ? "443" : "80");
  t.path = std::string(u.encoded_path());
  if (t.path.empty()) t.path = "/";
  if (u.has_query()) t.path += "?" + std::string(u.encoded_query());
  return t;
}

http::request<http::string_body> request_of(const OutgoingRequest& req, const Target& t, const HttpClientOptions& o) {
  http::request<http::string_body> out;
  out.method(http::string_to_verb(req.method));
  if (out.method() == http::verb::unknown) throw HttpClientError("unknown method " + req.method);
  out.target(t.path);
  out.version(11);
  const bool default_port = (t.tls && t.port == "443") || (!t.tls && t.port == "80");
  out.set(http::field::host, default_port ? t.host : t.host + ":" + t.port);
  out.set(http::field::user_agent, o.user_agent);
  out.set(http::field::connection, "close");
  for (const auto& [k, v] : req.headers) {
    for (const std::string* text : {&k, &v})
      if (text->find_first_of("\r\n") != std::string::npos) throw HttpClientError("a header holds a line break");
    out.set(k, v);
  }
  out.body() = req.body;
  if (!req.body.empty() || out.method() == http::verb::post || out.method() == http::verb::put) out.prepare_payload();
  return out;
}

IncomingResponse response_of(const http::response<http::string_body>& res) {
  IncomingResponse in;
  in.status = static_cast<int>(res.result_int());
  for (const auto& f : res) {
    const std::string name = lower(std::string(f.name_string()));
    auto& v = in.headers[name];
    v = v.empty() ? std::string(f.value()) : v + ", " + std::string(f.value());
  }
  in.body = res.body();
  return in;
}

}  // namespace

BeastHttpClient::BeastHttpClient(HttpClientOptions options) : options_(std::move(options)) {}

std::string check_outgoing_url(const std::string& url, const std::vector<std::string>& insecure_hosts) {
  if (url.size() > 2000) return "longer than 2000 characters";
  std::string why;
  const auto t = parse_target(url, &why);
  if (!t) return why;
  if (!t->tls && std::find(insecure_hosts.begin(), insecure_hosts.end(), t->host) == insecure_hosts.end())
    return "it must be https (plain http only to hosts listed in lti_insecure_platform_hosts)";
  return "";
}

std::string BeastHttpClient::check_url(const std::string& url) const {
  return check_outgoing_url(url, options_.insecure_hosts);
}

IncomingResponse BeastHttpClient::send(const OutgoingRequest& req) {
  std::string why = check_url(req.url);
  if (!why.empty()) throw HttpClientError(req.url.substr(0, 200) + ": " + why);
  const Target t = *parse_target(req.url, &why);
  auto out = request_of(req, t, options_);
  const std::string where = req.method + " " + t.host + ":" + t.port;
  // Every step asynchronous on a private io_context run for at most the deadline: blocking calls
  // of Asio have no timeout (a silent or trickling peer would hold the thread forever). The
  // handlers refer to this frame's objects; those outlive io.run_for, and handlers still pending
  // when it returns are destroyed with the io_context without being called. No TLS close_notify
  // is waited for: the answer is complete when its body is.
  asio::io_context io;
  tcp::resolver resolver(io);
  beast::tcp_stream plain(io);
  asio::ssl::context ctx(asio::ssl::context::tls_client);
  std::optional<beast::ssl_stream<beast::tcp_stream>> tls;
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(options_.max_body_bytes);
  parser.header_limit(64 * 1024);
  std::optional<IncomingResponse> result;
  std::string failure;
  auto fail = [&](const beast::error_code& ec, const char* step) { failure = std::string(step) + ": " + ec.message(); };
  auto exchange = [&](auto& stream) {
    http::async_write(stream, out, [&](beast::error_code ec, std::size_t) {
      if (ec) return fail(ec, "sending the request");
      http::async_read(stream, buffer, parser, [&](beast::error_code ec2, std::size_t) {
        if (ec2) return fail(ec2, "reading the answer");
        result = response_of(parser.get());
      });
    });
  };
  const bool private_allowed =
      std::find(options_.insecure_hosts.begin(), options_.insecure_hosts.end(), t.host) != options_.insecure_hosts.end() ||
      std::find(options_.private_hosts.begin(), options_.private_hosts.end(), t.host) != options_.private_hosts.end();
  std::vector<tcp::endpoint> endpoints;
  resolver.async_resolve(t.host, t.port, [&](beast::error_code ec, tcp::resolver::results_type found) {
    if (ec) return fail(ec, "resolving the host");
    for (const auto& e : found)
      if (private_allowed || !non_public_address(e.endpoint().address())) endpoints.push_back(e.endpoint());
    if (endpoints.empty()) {
      failure = "the host resolves only to loopback, private or link-local addresses, which the lab does not reach "
                "for a host not listed in lti_private_hosts";
      return;
    }
    if (!t.tls) {
      plain.expires_after(options_.timeout);
      plain.async_connect(endpoints, [&](beast::error_code ec2, const tcp::endpoint&) {
        if (ec2) return fail(ec2, "connecting");
        exchange(plain);
      });
      return;
    }
    ctx.set_default_verify_paths();
    ctx.set_verify_mode(asio::ssl::verify_peer);
    tls.emplace(io, ctx);
    // SNI (SSL_set_tlsext_host_name, written out: the macro casts in the C style)
    if (SSL_ctrl(tls->native_handle(), SSL_CTRL_SET_TLSEXT_HOSTNAME, TLSEXT_NAMETYPE_host_name,
                 const_cast<char*>(t.host.c_str())) != 1) {
      failure = "cannot set the TLS server name";
      return;
    }
    tls->set_verify_callback(asio::ssl::host_name_verification(t.host));
    beast::get_lowest_layer(*tls).expires_after(options_.timeout);
    beast::get_lowest_layer(*tls).async_connect(endpoints, [&](beast::error_code ec2, const tcp::endpoint&) {
      if (ec2) return fail(ec2, "connecting");
      tls->async_handshake(asio::ssl::stream_base::client, [&](beast::error_code ec3) {
        if (ec3) return fail(ec3, "the TLS handshake");
        exchange(*tls);
      });
    });
  });
  try {
    io.run_for(options_.timeout);
  } catch (const std::exception& e) {
    throw HttpClientError(where + ": " + e.what());
  }
  if (result) return std::move(*result);
  if (!failure.empty()) throw HttpClientError(where + ": " + failure);
  throw HttpClientError(where + ": no answer within " + std::to_string(options_.timeout.count()) + " ms");
}

std::string url_origin(const std::string& url) {
  std::string why;
  const auto t = parse_target(url, &why);
  if (!t) return "";
  const std::string host = lower(t->host);
  for (char c : host)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '-' && c != ':' && c != '[' && c != ']') return "";
  const bool default_port = (t->tls && t->port == "443") || (!t->tls && t->port == "80");
  return std::string(t->tls ? "https://" : "http://") + host + (default_port ? "" : ":" + t->port);
}

std::vector<std::string> split_list(const std::string& text) {
  std::vector<std::string> out;
  std::size_t at = 0;
  while (at <= text.size()) {
    std::size_t comma = text.find(',', at);
    if (comma == std::string::npos) comma = text.size();
    std::string item = text.substr(at, comma - at);
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    if (!item.empty()) out.push_back(item);
    at = comma + 1;
  }
  return out;
}

std::string form_encode(const std::vector<std::pair<std::string, std::string>>& fields) {
  static const char* hex = "0123456789ABCDEF";
  std::string out;
  auto put = [&](const std::string& s) {
    for (unsigned char c : s) {
      if (std::isalnum(c) || c == '-' || c == '.' || c == '_' || c == '~') out += static_cast<char>(c);
      else if (c == ' ') out += '+';
      else {
        out += '%';
        out += hex[c >> 4];
        out += hex[c & 15];
      }
    }
  };
  for (const auto& [k, v] : fields) {
    if (!out.empty()) out += '&';
    put(k);
    out += '=';
    put(v);
  }
  return out;
}

}  // namespace maglev::server

namespace maglev::server {

std::string body_excerpt(const std::string& body, std::size_t max) {
  const auto first = body.find_first_not_of(" \t\r\n");
  if (first == std::string::npos) return "(no text)";
  const auto last = body.find_last_not_of(" \t\r\n");
  return config::excerpt(body.substr(first, last - first + 1), max);
}

bool non_public_address(const boost::asio::ip::address& a) {
  if (a.is_v6()) {
    const auto v6 = a.to_v6();
    if (v6.is_v4_mapped()) return non_public_address(boost::asio::ip::make_address_v4(boost::asio::ip::v4_mapped, v6));
    const auto b = v6.to_bytes();
    return v6.is_loopback() || v6.is_unspecified() || v6.is_link_local() || v6.is_site_local() || v6.is_multicast() ||
           (b[0] & 0xfe) == 0xfc;   // fc00::/7, unique local
  }
  const auto v4 = a.to_v4().to_uint();
  auto in = [&](std::uint32_t net, int bits) { return (v4 >> (32 - bits)) == (net >> (32 - bits)); };
  return in(0x00000000, 8) || in(0x0a000000, 8) || in(0x7f000000, 8) || in(0xa9fe0000, 16) || in(0xac100000, 12) ||
         in(0xc0a80000, 16) || in(0x64400000, 10) || in(0xe0000000, 4) || in(0xf0000000, 4);
}

}  // namespace maglev::server
