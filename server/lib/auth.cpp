// Passwords (argon2id) and tokens with libsodium.
#include "maglev/server/auth.h"

#include <sodium.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <stdexcept>
#include <vector>

namespace maglev::server {

void init_crypto() {
  static const int rc = sodium_init();   // thread-safe static init; sodium_init is idempotent
  if (rc < 0) throw std::runtime_error("libsodium could not be initialized");
}

std::string hash_password(const std::string& password, HashCost cost) {
  init_crypto();
  unsigned long long ops = crypto_pwhash_OPSLIMIT_INTERACTIVE;
  size_t mem = crypto_pwhash_MEMLIMIT_INTERACTIVE;
  if (cost == HashCost::moderate) {
    ops = crypto_pwhash_OPSLIMIT_MODERATE;
    mem = crypto_pwhash_MEMLIMIT_MODERATE;
  } else if (cost == HashCost::minimal) {
    ops = crypto_pwhash_OPSLIMIT_MIN;
    mem = crypto_pwhash_MEMLIMIT_MIN;
  }
  char out[crypto_pwhash_STRBYTES];
  if (crypto_pwhash_str_alg(out, password.data(), password.size(), ops, mem,
                            crypto_pwhash_ALG_ARGON2ID13) != 0)
    throw std::runtime_error("password hashing ran out of memory");
  return std::string(out);
}

bool verify_password(const std::string& hash, const std::string& password) {
  init_crypto();
  if (hash.empty() || hash.size() >= crypto_pwhash_STRBYTES) return false;
  return crypto_pwhash_str_verify(hash.c_str(), password.data(), password.size()) == 0;
}

std::string new_token() {
  init_crypto();
  unsigned char bytes[32];
  randombytes_buf(bytes, sizeof bytes);
  char out[sodium_base64_ENCODED_LEN(32, sodium_base64_VARIANT_URLSAFE_NO_PADDING)];
  sodium_bin2base64(out, sizeof out, bytes, sizeof bytes, sodium_base64_VARIANT_URLSAFE_NO_PADDING);
  return std::string(out);
}

std::string token_hash(const std::string& token) {
  init_crypto();
  unsigned char h[32];
  crypto_generichash(h, sizeof h, reinterpret_cast<const unsigned char*>(token.data()), token.size(),
                     nullptr, 0);
  char hex[2 * sizeof h + 1];
  sodium_bin2hex(hex, sizeof hex, h, sizeof h);
  return std::string(hex);
}

std::string random_password() {
  init_crypto();
  static constexpr char kAlphabet[] = "abcdefghijkmnpqrstuvwxyzABCDEFGHJKLMNPQRSTUVWXYZ23456789";
  std::string out;
  for (int i = 0; i < 16; ++i)
    out += kAlphabet[randombytes_uniform(static_cast<uint32_t>(sizeof kAlphabet - 1))];
  return out;
}

std::string check_password_rules(const std::string& password) {
  if (password.size() < 8) return "must be at least 8 characters";
  if (password.size() > 256) return "must be at most 256 bytes";
  return "";
}

std::string check_username_rules(const std::string& username) {
  if (username.empty() || username.size() > 64) return "must be 1 to 64 characters";
  for (char c : username) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '@' || c == '-';
    if (!ok) return "may contain only letters, digits and . _ @ -";
  }
  return "";
}

void verify_dummy_password(const std::string& password, HashCost cost) {
  // One hash per cost, made once, of a password nobody knows.
  static std::mutex mutex;
  static std::map<HashCost, std::string> hashes;
  std::string hash;
  {
    std::lock_guard lock(mutex);
    auto& h = hashes[cost];
    if (h.empty()) h = hash_password(random_password() + random_password(), cost);
    hash = h;
  }
  (void)verify_password(hash, password);
}

namespace {

std::string base64url(const unsigned char* data, std::size_t n) {
  std::string out(sodium_base64_ENCODED_LEN(n, sodium_base64_VARIANT_URLSAFE_NO_PADDING), '\0');
  sodium_bin2base64(out.data(), out.size(), data, n, sodium_base64_VARIANT_URLSAFE_NO_PADDING);
  out.resize(std::strlen(out.c_str()));
  return out;
}

bool from_base64url(std::string_view text, std::string* out, std::size_t max_bytes) {
  out->assign(max_bytes, '\0');
  std::size_t n = 0;
  if (sodium_base642bin(reinterpret_cast<unsigned char*>(out->data()), max_bytes, text.data(), text.size(), nullptr, &n,
                        nullptr, sodium_base64_VARIANT_URLSAFE_NO_PADDING) != 0)
    return false;
  out->resize(n);
  return true;
}

std::string device_mac(const std::string& key, const std::string& username, const std::string& nonce) {
  const std::string message = username + '\n' + nonce;
  unsigned char mac[crypto_auth_BYTES];
  crypto_auth(mac, reinterpret_cast<const unsigned char*>(message.data()), message.size(),
              reinterpret_cast<const unsigned char*>(key.data()));
  return std::string(reinterpret_cast<const char*>(mac), sizeof mac);
}

}  // namespace

std::string make_device_cookie(const std::string& key, const std::string& username) {
  init_crypto();
  if (key.size() < crypto_auth_KEYBYTES) throw std::invalid_argument("device cookie key too short");
  unsigned char nonce[16];
  randombytes_buf(nonce, sizeof nonce);
  const std::string n(reinterpret_cast<const char*>(nonce), sizeof nonce);
  const std::string mac = device_mac(key, username, n);
  return base64url(reinterpret_cast<const unsigned char*>(username.data()), username.size()) + "." +
         base64url(nonce, sizeof nonce) + "." +
         base64url(reinterpret_cast<const unsigned char*>(mac.data()), mac.size());
}

std::string device_cookie_nonce(const std::string& key, std::string_view cookie, const std::string& username) {
  init_crypto();
  if (key.size() < crypto_auth_KEYBYTES || cookie.empty() || cookie.size() > 256) return "";
  const auto a = cookie.find('.');
  const auto b = a == std::string_view::npos ? a : cookie.find('.', a + 1);
  if (b == std::string_view::npos) return "";
  std::string name, nonce, mac;
  if (!from_base64url(cookie.substr(0, a), &name, 128) || !from_base64url(cookie.substr(a + 1, b - a - 1), &nonce, 64) ||
      !from_base64url(cookie.substr(b + 1), &mac, 64))
    return "";
  if (name != username || nonce.size() != 16 || mac.size() != crypto_auth_BYTES) return "";
  const std::string expected = device_mac(key, username, nonce);
  if (sodium_memcmp(expected.data(), mac.data(), mac.size()) != 0) return "";
  return std::string(cookie.substr(a + 1, b - a - 1));
}

double FailureThrottle::wait_s(const std::string& key, clock::time_point now) {
  std::lock_guard lock(mutex_);
  auto it = entries_.find(key);
  if (it == entries_.end() || now >= it->second.blocked_until) return 0.0;
  return std::chrono::duration<double>(it->second.blocked_until - now).count();
}

void FailureThrottle::failed(const std::string& key, const Policy& policy, clock::time_point now) {
  std::lock_guard lock(mutex_);
  if (now >= next_sweep_ || entries_.size() >= max_keys_) sweep(now);
  Entry& e = entries_[key];
  if (e.failures > 0 && now >= e.forget_at) e = Entry{};
  ++e.failures;
  e.last_failure = now;
  const auto keep = std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(policy.max_delay_s));
  e.forget_at = now + keep;
  const int over = e.failures - policy.free_failures;   // 1 for the first failure past the free ones
  if (over > 0) {
    const double delay = over > 40 ? policy.max_delay_s : std::min(policy.max_delay_s, std::ldexp(1.0, over - 1));
    e.blocked_until = now + std::chrono::duration_cast<clock::duration>(std::chrono::duration<double>(delay));
    e.forget_at = e.blocked_until + keep;
  }
}

void FailureThrottle::succeeded(const std::string& key) {
  std::lock_guard lock(mutex_);
  entries_.erase(key);
}

std::size_t FailureThrottle::size() const {
  std::lock_guard lock(mutex_);
  return entries_.size();
}

void FailureThrottle::sweep(clock::time_point now) {
  next_sweep_ = now + std::chrono::seconds(10);
  for (auto it = entries_.begin(); it != entries_.end();) {
    if (now >= it->second.forget_at) it = entries_.erase(it);
    else ++it;
  }
  if (entries_.size() < max_keys_) return;
  // Still full: drop the tenth of the keys whose last failure is oldest.
  std::vector<clock::time_point> times;
  times.reserve(entries_.size());
  for (const auto& [k, e] : entries_) times.push_back(e.last_failure);
  const std::size_t cut = std::max<std::size_t>(1, times.size() / 10);
  std::nth_element(times.begin(), times.begin() + static_cast<std::ptrdiff_t>(cut - 1), times.end());
  const auto oldest = times[cut - 1];
  std::size_t dropped = 0;
  for (auto it = entries_.begin(); it != entries_.end() && dropped < cut;) {
    if (it->second.last_failure <= oldest) {
      it = entries_.erase(it);
      ++dropped;
    } else {
      ++it;
    }
  }
}

}  // namespace maglev::server
