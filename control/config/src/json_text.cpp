// Bounded reading of JSON text and safe excerpts for messages (json_text.h).
#include "maglev/config/json_text.h"

#include "maglev/config/experiment.h"

#include <cstdint>
#include <cstdio>

namespace maglev::config {

using nlohmann::json;

namespace {

// Length of the UTF-8 sequence starting at s[i] and its code point, or 0 when it is not
// well-formed (RFC 3629: no overlong forms, no surrogates, at most U+10FFFF).
std::size_t utf8_sequence(std::string_view s, std::size_t i, std::uint32_t* cp) {
  const auto b = [&](std::size_t k) { return static_cast<std::uint8_t>(s[k]); };
  const std::uint8_t c = b(i);
  if (c < 0x80) {
    *cp = c;
    return 1;
  }
  std::size_t n = 0;
  std::uint32_t v = 0, min = 0;
  if ((c & 0xE0) == 0xC0) {
    n = 2;
    v = c & 0x1F;
    min = 0x80;
  } else if ((c & 0xF0) == 0xE0) {
    n = 3;
    v = c & 0x0F;
    min = 0x800;
  } else if ((c & 0xF8) == 0xF0) {
    n = 4;
    v = c & 0x07;
    min = 0x10000;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  for (std::size_t k = 1; k < n; ++k) {
    if ((b(i + k) & 0xC0) != 0x80) return 0;
    v = (v << 6) | (b(i + k) & 0x3F);
  }
  if (v < min || v > 0x10FFFF || (v >= 0xD800 && v <= 0xDFFF)) return 0;
  *cp = v;
  return n;
}

// The first byte offset at which the nesting of arrays and objects exceeds max_depth, or npos.
// Brackets inside strings do not count; the text need not be valid JSON (the parser decides).
std::size_t too_deep_at(std::string_view text, int max_depth) {
  int depth = 0;
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') ++i;
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') in_string = true;
    else if (c == '[' || c == '{') {
      if (++depth > max_depth) return i;
    } else if (c == ']' || c == '}') {
      --depth;
    }
  }
  return std::string_view::npos;
}

// nlohmann's parse_error text without its "[json.exception...] " prefix and its "; last read:
// '...'" suffix (which repeats the input), e.g. "syntax error while parsing value - invalid
// literal".
std::string parser_reason(const std::string& what) {
  std::string s = what;
  if (auto p = s.find("] "); p != std::string::npos && s.rfind("[json.exception", 0) == 0) s = s.substr(p + 2);
  if (auto p = s.find("; last read:"); p != std::string::npos) s = s.substr(0, p);
  if (auto p = s.find(": "); p != std::string::npos && s.rfind("parse error", 0) == 0) s = s.substr(p + 2);
  return excerpt(s, 160);
}

}  // namespace

std::size_t invalid_utf8_at(std::string_view text) {
  std::uint32_t cp = 0;
  for (std::size_t i = 0; i < text.size();) {
    const std::size_t n = utf8_sequence(text, i, &cp);
    if (n == 0) return i;
    i += n;
  }
  return std::string_view::npos;
}

std::string excerpt(std::string_view bytes, std::size_t max_bytes) {
  std::string out;
  std::uint32_t cp = 0;
  for (std::size_t i = 0; i < bytes.size();) {
    std::size_t n = utf8_sequence(bytes, i, &cp);
    std::string piece;
    if (n == 0 || cp < 0x20 || cp == 0x7F || (cp >= 0x80 && cp < 0xA0)) {
      const std::size_t raw = n == 0 ? 1 : n;
      for (std::size_t k = 0; k < raw; ++k) {
        char buf[8];
        std::snprintf(buf, sizeof buf, "\\x%02X", static_cast<unsigned>(static_cast<std::uint8_t>(bytes[i + k])));
        piece += buf;
      }
      n = raw;
    } else {
      piece.assign(bytes.substr(i, n));
    }
    if (out.size() + piece.size() > max_bytes) {
      out += "\xE2\x80\xA6";   // …
      return out;
    }
    out += piece;
    i += n;
  }
  return out;
}

std::string short_dump(const json& value, std::size_t max_bytes) {
  // A value from the parser is at most kMaxJsonDepth deep, so dump() does not recurse far.
  const std::string text = safe_dump(value);
  return text.size() <= max_bytes ? text : excerpt(text, max_bytes);
}

json parse_json_text(std::string_view text, int max_depth) {
  if (const auto at = invalid_utf8_at(text); at != std::string_view::npos)
    throw JsonTextError("not valid UTF-8 at byte " + std::to_string(at) + " (JSON text must be UTF-8)", at);
  if (const auto at = too_deep_at(text, max_depth); at != std::string_view::npos)
    throw JsonTextError("nesting deeper than " + std::to_string(max_depth) + " levels (the limit) at byte " +
                            std::to_string(at),
                        at);
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    const std::size_t at = e.byte > 0 ? e.byte - 1 : 0;
    std::string near;
    if (at < text.size()) near = " near '" + excerpt(text.substr(at, 24), 24) + "'";
    throw JsonTextError("invalid JSON at byte " + std::to_string(at) + ": " + parser_reason(e.what()) + near, at);
  } catch (const json::out_of_range& e) {
    // 406: "number overflow parsing '1e999999'"
    std::string what = e.what(), token;
    if (auto p = what.find("parsing '"); p != std::string::npos) {
      token = what.substr(p + 9);
      if (!token.empty() && token.back() == '\'') token.pop_back();
    }
    throw JsonTextError("a number is outside the range of a double (about ±1.8e308)" +
                            (token.empty() ? std::string() : ": " + excerpt(token, 24)),
                        0);
  } catch (const json::exception& e) {
    throw JsonTextError(std::string("invalid JSON: ") + parser_reason(e.what()), 0);
  }
}

std::vector<ConfigIssue> bounded_issues(std::vector<ConfigIssue> issues) {
  constexpr std::size_t kMaxIssues = 50;
  const std::size_t total = issues.size();
  if (total > kMaxIssues) issues.resize(kMaxIssues);
  for (auto& i : issues) {
    if (i.path.size() > 200 || !valid_utf8(i.path)) i.path = excerpt(i.path, 200);
    if (i.value.size() > 80 || !valid_utf8(i.value)) i.value = excerpt(i.value, 80);
    if (i.message.size() > 400 || !valid_utf8(i.message)) i.message = excerpt(i.message, 400);
  }
  if (total > kMaxIssues)
    issues.push_back({"", "", "and " + std::to_string(total - kMaxIssues) + " more problems (the first " +
                                  std::to_string(kMaxIssues) + " are listed)"});
  return issues;
}

json issues_json(const std::vector<ConfigIssue>& issues) {
  json list = json::array();
  for (const auto& i : issues) {
    json v = nullptr;
    if (!i.value.empty()) {
      v = json::parse(i.value, nullptr, false);
      if (v.is_discarded()) v = i.value;   // cut by bounded_issues: no longer JSON, kept as text
    }
    list.push_back({{"path", i.path}, {"value", v}, {"message", i.message}});
  }
  return list;
}

}  // namespace maglev::config
