// JSON text from outside (request bodies, uploaded documents, files) read with bounds, and the
// pieces of it that may go into an error message. Everything the lab reads as JSON goes through
// parse_json_text: the HTTP layer, the command line, the rig file and the server's config file.
//
// nlohmann::json itself accepts any nesting depth (a copy, a dump() or a destructor of 100,000
// nested arrays recurses that deep and overflows the stack), reports invalid UTF-8 with the
// offending bytes in its message ("last read: ..."), and throws out_of_range for a number beyond
// a double's range. parse_json_text refuses all three with a JsonTextError whose message names
// the problem, its byte offset and the limit, and never holds a byte of the input that is not
// valid, printable UTF-8.
#pragma once

#include <nlohmann/json.hpp>

#include <cstddef>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

namespace maglev::config {

struct ConfigIssue;   // experiment.h

// The deepest nesting of arrays and objects accepted (the lab's documents are 6 deep).
inline constexpr int kMaxJsonDepth = 64;

class JsonTextError : public std::runtime_error {
 public:
  JsonTextError(std::string message, std::size_t offset) : std::runtime_error(std::move(message)), offset_(offset) {}
  std::size_t offset() const { return offset_; }   // byte offset of the problem in the text

 private:
  std::size_t offset_;
};

// Parses `text` as one JSON value. Throws JsonTextError for invalid JSON, invalid UTF-8,
// nesting deeper than max_depth ("nesting deeper than 64 levels (the limit) at byte N") and
// numbers outside a double's range.
nlohmann::json parse_json_text(std::string_view text, int max_depth = kMaxJsonDepth);

// The byte offset of the first byte of `text` that is not well-formed UTF-8 (overlong forms,
// surrogates and code points above U+10FFFF are not), or npos when all of it is.
std::size_t invalid_utf8_at(std::string_view text);
inline bool valid_utf8(std::string_view text) { return invalid_utf8_at(text) == std::string_view::npos; }

// At most max_bytes of `bytes` as printable text for a message or a log line: valid UTF-8 is
// kept (cut at a character boundary), other bytes and control characters become \xNN, and
// "…" marks a cut. Always valid UTF-8.
std::string excerpt(std::string_view bytes, std::size_t max_bytes = 40);

// value.dump() for an error message: at most max_bytes, cut with "…" (then no longer JSON).
std::string short_dump(const nlohmann::json& value, std::size_t max_bytes = 80);

// dump() that never throws for a string that is not valid UTF-8 (such bytes become U+FFFD):
// every answer of the server is written with it.
inline std::string safe_dump(const nlohmann::json& value) {
  return value.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

// The issues of a refusal, bounded for an answer: at most 50 issues (then one that says how
// many more), paths of at most 200 bytes, values of at most 80 and messages of at most 400,
// each through excerpt(). Used by every error type that carries ConfigIssues.
std::vector<ConfigIssue> bounded_issues(std::vector<ConfigIssue> issues);
// [{"path", "value", "message"}, ...]: the value as JSON when its text still is JSON, else as the
// (cut) text.
nlohmann::json issues_json(const std::vector<ConfigIssue>& issues);

}  // namespace maglev::config
