// Passwords and tokens (libsodium). Passwords are hashed with argon2id (crypto_pwhash_str);
// tokens are 32 random bytes, base64url, and only their BLAKE2b hash is stored, so a copy of
// the database does not hand out live sessions.
#pragma once

#include <chrono>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>

namespace maglev::server {

// argon2id cost. `interactive` is libsodium's recommendation for logins (64 MiB, ~0.1–0.5 s on
// this kind of machine); `moderate` 256 MiB; `minimal` (libsodium's minimum) is for tests only.
enum class HashCost { interactive, moderate, minimal };

// Initializes libsodium (idempotent, thread-safe). Throws std::runtime_error when it cannot.
void init_crypto();
// crypto_pwhash_str with argon2id. Throws std::runtime_error (out of memory).
std::string hash_password(const std::string& password, HashCost cost = HashCost::interactive);
bool verify_password(const std::string& hash, const std::string& password);
// A new random token (43 base64url characters) and the hash stored for it.
std::string new_token();
std::string token_hash(const std::string& token);
// A random password for the demo accounts (16 characters, letters and digits).
std::string random_password();
// Accepted passwords: 8..256 bytes. Returns "" or what is wrong.
std::string check_password_rules(const std::string& password);
// Accepted usernames: 1..64 of [A-Za-z0-9._@-]. Returns "" or what is wrong.
std::string check_username_rules(const std::string& username);

// Failed sign-in attempts per key (a user name, or a client address) in a fixed one-minute
// window: a key with `limit` failures in its window is refused until the window ends.
// Successful sign-ins do not count, so a class behind one NAT address can sign in at once.
class LoginLimiter {
 public:
  explicit LoginLimiter(int failures_per_minute) : limit_(failures_per_minute) {}
  bool blocked(const std::string& key, std::chrono::steady_clock::time_point now, int limit_factor = 1);
  void failed(const std::string& key, std::chrono::steady_clock::time_point now);

 private:
  struct Window {
    std::chrono::steady_clock::time_point start;
    int count = 0;
  };
  int limit_;
  std::mutex mutex_;
  std::map<std::string, Window> windows_;
};

}  // namespace maglev::server
