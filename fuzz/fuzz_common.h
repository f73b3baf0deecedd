// Shared by the libFuzzer targets of fuzz/ (docs/security.md, "Fuzzing"): the property checks,
// and the planted bug that shows a target can fail.
//
// Each target checks properties beyond "does not crash" (the sanitizers see to that): every
// refusal is one of the documented error types with a short, valid UTF-8 message; answers are
// valid JSON; an accepted document reads back the same. A broken property aborts, which libFuzzer
// reports as a crash and keeps as an artifact.
//
// The planted bug: with MAGLEV_FUZZ_PLANT=1 in the environment, each target reads a byte past a
// heap buffer (AddressSanitizer's heap-buffer-overflow) when an input reaches a condition that
// only mutation reaches (none of the seeds does): deep in the code under test, an accepted
// experiment whose name holds "planted-bug", a refusal that names a value holding "planted-bug",
// a POST to a course refused as not JSON. The *_finds_the_planted_bug tests run each
// target that way and pass only when it fails: a fuzzer that cannot find that would not find a
// real bug either.
#pragma once

#include "maglev/config/json_text.h"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>
#include <string_view>

namespace maglev_fuzz {

[[noreturn]] inline void broken(const std::string& what) {
  std::fprintf(stderr, "fuzz property broken: %s\n", maglev::config::excerpt(what, 400).c_str());
  std::abort();
}

inline void check(bool ok, const std::string& what) {
  if (!ok) broken(what);
}

// A refusal's message: bounded and valid UTF-8 (it is shown to users and logged).
inline void check_message(std::string_view message, std::size_t max_bytes = 40000) {
  check(maglev::config::valid_utf8(message), "a message that is not valid UTF-8");
  check(message.size() <= max_bytes, "a message of " + std::to_string(message.size()) + " bytes");
}

inline bool planted() {
  static const bool on = std::getenv("MAGLEV_FUZZ_PLANT") != nullptr;
  return on;
}

// strcmp through a pointer the compiler cannot see through: the call reaches the sanitizer's
// interceptor, whose hook hands the constant to libFuzzer (which then tries it in its inputs).
inline bool same_text(const std::string& text, const char* constant) {
  static int (*volatile compare)(const char*, const char*) = &std::strcmp;
  return compare(text.c_str(), constant) == 0;
}
inline bool holds_text(const std::string& text, const char* constant) {
  static const char* (*volatile search)(const char*, const char*) = &std::strstr;
  return search(text.c_str(), constant) != nullptr;
}

// A refusal's issues name a value holding "planted-bug" (a value the parser was given and refused).
template <class Issues>
bool refused_planted_value(const Issues& issues) {
  for (const auto& i : issues)
    if (holds_text(i.value, "planted-bug")) return true;
  return false;
}

// The planted bug: one byte read past the end of a heap buffer.
inline void planted_bug() {
  auto buffer = std::make_unique<char[]>(16);
  volatile char* p = buffer.get();
  std::fprintf(stderr, "planted bug reached: reading past a buffer\n");
  std::fprintf(stderr, "%d\n", static_cast<int>(p[16]));
}

}  // namespace maglev_fuzz
