// Who is asking: the client's address and whether it came over TLS, behind trusted reverse
// proxies (docs/security.md, docs/deploy.md).
//
// The server has no TLS listener of its own; in production it sits behind a proxy (nginx, the
// container platform's) that terminates TLS and passes the client on in X-Forwarded-For and
// X-Forwarded-Proto. Those headers are anyone's to write, so they are believed only when the
// connection comes from a trusted proxy (the trusted_proxies option), and X-Forwarded-For is
// read from the right: the rightmost address that is not itself a trusted proxy is the client.
// Everything keyed by client (sign-in throttling, logs) uses that address; an IPv6 client is
// keyed by its /64, which one household or attacker holds whole.
#pragma once

#include <boost/asio/ip/address.hpp>

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace maglev::server {

class TrustedProxies {
 public:
  TrustedProxies() = default;
  // "127.0.0.1, 10.0.0.0/8, ::1, fd00::/8". Throws std::invalid_argument naming a bad entry.
  explicit TrustedProxies(std::string_view list);
  bool contains(const boost::asio::ip::address& a) const;
  bool empty() const { return blocks_.empty(); }

 private:
  struct Block {
    boost::asio::ip::address network;
    unsigned prefix = 0;
  };
  std::vector<Block> blocks_;
};

struct ClientInfo {
  std::string address;   // the client's address as text (the peer's without a trusted proxy)
  std::string key;       // address for throttling: IPv4 as is, IPv6 by its /64 prefix
  bool secure = false;   // the request reached a trusted proxy over TLS (X-Forwarded-Proto: https)
};

// peer: the connection's remote address (text); x_forwarded_for / x_forwarded_proto: the
// headers' values ("" when absent).
ClientInfo resolve_client(const TrustedProxies& proxies, const std::string& peer, std::string_view x_forwarded_for,
                          std::string_view x_forwarded_proto);

}  // namespace maglev::server
