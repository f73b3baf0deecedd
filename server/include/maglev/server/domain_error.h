// The one error type of the lab's domain (sessions, rigs, admission, limits): it says what kind
// of refusal it is, not how a protocol reports it. The HTTP layer maps each kind to a status in
// one place (http_status() in server/lib/api.cpp); the command line prints the message.
#pragma once

#include <stdexcept>
#include <string>

namespace maglev::server {

enum class ErrorKind {
  invalid,       // the request itself is wrong (400)
  forbidden,     // the caller may not do this (403)
  not_found,     // no such thing, or not one the caller may see (404)
  conflict,      // not in the state that allows it now: not running, slot not held (409)
  too_large,     // over a size limit: samples per run, storage quota (413)
  busy,          // a limit on things at once: sessions, changes waiting, replays (429)
  unavailable,   // the server cannot now: storage behind, shutting down (503)
};

class DomainError : public std::runtime_error {
 public:
  DomainError(ErrorKind kind, std::string message, int retry_after_s = 0)
      : std::runtime_error(std::move(message)), kind_(kind), retry_after_s_(retry_after_s) {}
  ErrorKind kind() const { return kind_; }
  int retry_after_s() const { return retry_after_s_; }   // > 0: worth trying again after this long

 private:
  ErrorKind kind_;
  int retry_after_s_;
};

}  // namespace maglev::server
