// The client behind trusted reverse proxies (client_address.h).
#include "maglev/server/client_address.h"

#include "maglev/config/json_text.h"

#include <boost/asio/ip/address_v6.hpp>

#include <array>
#include <stdexcept>

namespace maglev::server {

namespace ip = boost::asio::ip;

namespace {

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// An IPv4-mapped IPv6 address (::ffff:a.b.c.d) as the IPv4 address it is.
ip::address unmapped(const ip::address& a) {
  if (a.is_v6() && a.to_v6().is_v4_mapped()) return ip::make_address_v4(ip::v4_mapped, a.to_v6());
  return a;
}

bool parse_address(std::string_view text, ip::address* out) {
  text = trim(text);
  // "[2001:db8::1]" and "[2001:db8::1]:443" as some proxies write them; "1.2.3.4:5678" too
  if (!text.empty() && text.front() == '[') {
    const auto close = text.find(']');
    if (close == std::string_view::npos) return false;
    text = text.substr(1, close - 1);
  } else if (const auto colon = text.find(':'); colon != std::string_view::npos && text.find(':', colon + 1) == std::string_view::npos) {
    text = text.substr(0, colon);
  }
  if (text.empty() || text.size() > 64) return false;
  boost::system::error_code ec;
  const auto a = ip::make_address(std::string(text), ec);
  if (ec) return false;
  *out = unmapped(a);
  return true;
}

bool in_block(const ip::address& a, const ip::address& net, unsigned prefix) {
  if (a.is_v4() != net.is_v4()) return false;
  std::array<unsigned char, 16> x{}, y{};
  std::size_t n = 0;
  if (a.is_v4()) {
    const auto p = a.to_v4().to_bytes(), q = net.to_v4().to_bytes();
    std::copy(p.begin(), p.end(), x.begin());
    std::copy(q.begin(), q.end(), y.begin());
    n = 4;
  } else {
    const auto p = a.to_v6().to_bytes(), q = net.to_v6().to_bytes();
    std::copy(p.begin(), p.end(), x.begin());
    std::copy(q.begin(), q.end(), y.begin());
    n = 16;
  }
  for (std::size_t i = 0; i < n && prefix > 0; ++i) {
    const unsigned bits = prefix >= 8 ? 8 : prefix;
    const auto mask = static_cast<unsigned char>(0xFFu << (8 - bits));
    if ((x[i] & mask) != (y[i] & mask)) return false;
    prefix -= bits;
  }
  return true;
}

std::string throttle_key(const ip::address& a) {
  if (a.is_v4()) return a.to_string();
  auto bytes = a.to_v6().to_bytes();
  for (std::size_t i = 8; i < 16; ++i) bytes[i] = 0;
  return ip::address_v6(bytes).to_string() + "/64";
}

}  // namespace

TrustedProxies::TrustedProxies(std::string_view list) {
  while (!list.empty()) {
    const auto comma = list.find(',');
    const std::string_view item = trim(list.substr(0, comma));
    list = comma == std::string_view::npos ? std::string_view{} : list.substr(comma + 1);
    if (item.empty()) continue;
    const auto slash = item.find('/');
    ip::address net;
    boost::system::error_code ec;
    net = ip::make_address(std::string(item.substr(0, slash)), ec);
    if (ec) throw std::invalid_argument("'" + config::excerpt(item) + "' is not an IP address or CIDR block");
    net = unmapped(net);
    unsigned prefix = net.is_v4() ? 32 : 128;
    if (slash != std::string_view::npos) {
      const std::string bits(item.substr(slash + 1));
      std::size_t used = 0;
      int p = -1;
      try {
        p = std::stoi(bits, &used);
      } catch (...) {
        used = 0;
      }
      if (used != bits.size() || bits.empty() || p < 0 || p > static_cast<int>(prefix))
        throw std::invalid_argument("'" + config::excerpt(item) + "': the prefix length must be 0.." + std::to_string(prefix));
      prefix = static_cast<unsigned>(p);
    }
    blocks_.push_back({net, prefix});
  }
}

bool TrustedProxies::contains(const ip::address& a) const {
  const auto u = unmapped(a);
  for (const auto& b : blocks_)
    if (in_block(u, b.network, b.prefix)) return true;
  return false;
}

ClientInfo resolve_client(const TrustedProxies& proxies, const std::string& peer, std::string_view x_forwarded_for,
                          std::string_view x_forwarded_proto) {
  ClientInfo info;
  ip::address client;
  if (!parse_address(peer, &client)) {
    info.address = info.key = "unknown";
    return info;
  }
  if (proxies.contains(client)) {
    // The proxy nearest to us speaks for the scheme: the last value of X-Forwarded-Proto.
    std::string_view proto = x_forwarded_proto;
    if (const auto comma = proto.rfind(','); comma != std::string_view::npos) proto = proto.substr(comma + 1);
    proto = trim(proto);
    info.secure = proto.size() == 5 && (proto[0] | 0x20) == 'h' && (proto[1] | 0x20) == 't' && (proto[2] | 0x20) == 't' &&
                  (proto[3] | 0x20) == 'p' && (proto[4] | 0x20) == 's';
    // From the right: each hop appends the address it saw; stop at the first one not ours.
    std::string_view rest = x_forwarded_for;
    while (!rest.empty()) {
      const auto comma = rest.rfind(',');
      const std::string_view item = comma == std::string_view::npos ? rest : rest.substr(comma + 1);
      rest = comma == std::string_view::npos ? std::string_view{} : rest.substr(0, comma);
      ip::address hop;
      if (!parse_address(item, &hop)) break;   // garbage: the last good hop stands
      client = hop;
      if (!proxies.contains(hop)) break;
    }
  }
  info.address = client.to_string();
  info.key = throttle_key(client);
  return info;
}

}  // namespace maglev::server
