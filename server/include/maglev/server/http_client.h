// Outgoing HTTP(S) requests from the server to an LMS (the LTI tool's key sets, token
// endpoint and services): Boost.Beast over Asio, TLS through Asio's OpenSSL stream with the
// system's CA certificates, the peer's certificate and host name verified. One request per
// connection, a deadline for the whole exchange, and a cap on the answer's size, so that a slow
// or hostile LMS costs a bounded time and memory. Plain http is refused unless the host is one
// the operator listed (a test LMS on loopback).
#pragma once

#include <boost/asio/ip/address.hpp>

#include <chrono>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace maglev::server {

class HttpClientError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct OutgoingRequest {
  std::string method = "GET";
  std::string url;
  std::vector<std::pair<std::string, std::string>> headers;
  std::string body;
};

struct IncomingResponse {
  int status = 0;
  std::map<std::string, std::string> headers;   // lower-case names; repeated ones joined with ", "
  std::string body;
  std::string header(const std::string& lower_name) const {
    auto it = headers.find(lower_name);
    return it == headers.end() ? std::string() : it->second;
  }
};

class HttpClient {
 public:
  virtual ~HttpClient() = default;
  // Throws HttpClientError (bad URL, refused scheme, DNS, connect, TLS, timeout, too large).
  virtual IncomingResponse send(const OutgoingRequest& request) = 0;
};

struct HttpClientOptions {
  std::chrono::milliseconds timeout{10000};
  std::size_t max_body_bytes = 4 << 20;
  std::vector<std::string> insecure_hosts;   // hosts where http:// is allowed (and private addresses)
  // Hosts that may resolve to a loopback, private, link-local or otherwise non-public address (an
  // LMS in the campus network). Any other host that resolves only to such addresses is refused,
  // so that a URL an LMS announces cannot aim the lab at its own network (SSRF).
  std::vector<std::string> private_hosts;
  std::string user_agent = "maglev-lab";
};

class BeastHttpClient final : public HttpClient {
 public:
  explicit BeastHttpClient(HttpClientOptions options);
  IncomingResponse send(const OutgoingRequest& request) override;
  // Whether `url` may be reached (https, or http to an insecure host); "" or why not.
  std::string check_url(const std::string& url) const;

 private:
  HttpClientOptions options_;
};

// Whether `url` may be reached: "" or why not (not an absolute http(s) URL, user information in
// it, or plain http to a host not in `insecure_hosts`).
std::string check_outgoing_url(const std::string& url, const std::vector<std::string>& insecure_hosts);

// Whether an address is one a URL from outside must not reach: loopback, private (RFC 1918,
// RFC 4193), link-local, shared (RFC 6598), unspecified, multicast, broadcast, or an IPv4-mapped
// IPv6 address of one of those.
bool non_public_address(const boost::asio::ip::address& address);

// scheme://host[:port] of an absolute http(s) URL, lower-case, for a CSP source list; "" when it
// is not one or its host holds anything but letters, digits, '.', '-', ':', '[' and ']'.
std::string url_origin(const std::string& url);

// The items of a comma-separated option ("a, b,c"), trimmed, empty ones left out.
std::vector<std::string> split_list(const std::string& comma_separated);

// A peer's answer body for an error message: surrounding white space dropped, at most `max`
// bytes, control characters escaped (config::excerpt).
std::string body_excerpt(const std::string& body, std::size_t max = 200);

// application/x-www-form-urlencoded of the pairs.
std::string form_encode(const std::vector<std::pair<std::string, std::string>>& fields);

}  // namespace maglev::server
