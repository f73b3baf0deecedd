// Passwords and tokens (libsodium). Passwords are hashed with argon2id (crypto_pwhash_str);
// tokens are 32 random bytes, base64url, and only their BLAKE2b hash is stored, so a copy of
// the database does not hand out live sessions.
#pragma once

#include <chrono>
#include <cstdint>
#include <cstddef>
#include <mutex>
#include <string>
#include <string_view>
#include <unordered_map>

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

// A dummy argon2id check at the given cost, for a sign-in with an unknown user name: it takes as
// long as a real one, so the answer's timing does not tell which names exist.
void verify_dummy_password(const std::string& password, HashCost cost);

// Device cookies (OWASP Authentication Cheat Sheet: "slow down online guessing attacks with
// device cookies"). A successful sign-in gives the browser a cookie that says "this browser
// signed in as NAME before", signed with the server's key (HMAC-SHA-512/256, crypto_auth). A
// later sign-in that carries a valid one for its name is throttled on that cookie alone, so that
// guesses from the same address (a class behind one NAT, everyone behind a proxy) cannot hold the
// user back. The value is base64url(name).base64url(nonce).base64url(mac).
std::string make_device_cookie(const std::string& key, const std::string& username);
// The cookie's nonce (base64url) when it is a valid device cookie for username, else "".
std::string device_cookie_nonce(const std::string& key, std::string_view cookie, const std::string& username);

// Growing delays after failures, per key (OWASP Authentication Cheat Sheet, "Protect against
// automated attacks"): the first `free_failures` failures of a key cost nothing; after that each
// failure makes the next try wait, 1 s, then twice as long each time, up to max_delay_s. A try
// while a key waits is refused by the caller (429 with Retry-After: wait_s) without being
// counted and without anything slept. A key's failures are forgotten max_delay_s after its last
// failure, and a success forgets them at once (succeeded). The table holds at most max_keys keys:
// expired ones go first, then the tenth that failed longest ago, so memory stays bounded under a
// flood of keys. Thread-safe. The time is passed in, so that it is tested without clocks.
class FailureThrottle {
 public:
  using clock = std::chrono::steady_clock;
  struct Policy {
    int free_failures = 5;
    double max_delay_s = 900.0;
  };
  explicit FailureThrottle(std::size_t max_keys = 100000) : max_keys_(max_keys) {}
  // Seconds until `key` may try again (0: now).
  double wait_s(const std::string& key, clock::time_point now);
  void failed(const std::string& key, const Policy& policy, clock::time_point now);
  void succeeded(const std::string& key);
  std::size_t size() const;

 private:
  struct Entry {
    int failures = 0;
    clock::time_point last_failure{};
    clock::time_point blocked_until{};
    clock::time_point forget_at{};
  };
  void sweep(clock::time_point now);   // with mutex_ held
  std::size_t max_keys_;
  mutable std::mutex mutex_;
  std::unordered_map<std::string, Entry> entries_;
  clock::time_point next_sweep_{};
};

}  // namespace maglev::server
