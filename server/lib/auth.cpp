// Passwords (argon2id) and tokens with libsodium.
#include "maglev/server/auth.h"

#include <sodium.h>

#include <algorithm>
#include <cmath>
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
