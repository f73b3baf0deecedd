// The process's resident memory, for the tests that check an export's memory stays flat
// (security_test.cpp, trace_mat_test.cpp). Meaningful in the release tree only: the sanitizer
// tree's AddressSanitizer keeps freed memory in its quarantine.
#pragma once

#include <fstream>
#include <string>

#if defined(__SANITIZE_ADDRESS__)
inline constexpr bool kResidentSizeMeaningful = false;
#else
inline constexpr bool kResidentSizeMeaningful = true;
#endif

// VmRSS of /proc/self/status, KiB (0 when unreadable).
inline long resident_kib() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return 0;
}
