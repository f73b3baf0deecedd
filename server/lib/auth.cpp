// Passwords (argon2id) and tokens with libsodium.
#include "maglev/server/auth.h"

#include <sodium.h>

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

bool LoginLimiter::blocked(const std::string& key, std::chrono::steady_clock::time_point now, int limit_factor) {
  std::lock_guard lock(mutex_);
  auto it = windows_.find(key);
  if (it == windows_.end()) return false;
  if (now - it->second.start >= std::chrono::minutes(1)) {
    windows_.erase(it);
    return false;
  }
  return it->second.count >= limit_ * limit_factor;
}

void LoginLimiter::failed(const std::string& key, std::chrono::steady_clock::time_point now) {
  std::lock_guard lock(mutex_);
  if (windows_.size() > 100000) windows_.clear();   // bounded memory under a flood of keys
  Window& w = windows_[key];
  if (w.count == 0 || now - w.start >= std::chrono::minutes(1)) {
    w.start = now;
    w.count = 0;
  }
  ++w.count;
}

}  // namespace maglev::server
