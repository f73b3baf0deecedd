// Names the calling thread (at most 15 characters, as Linux keeps them), so that top -H, perf
// and /proc/PID/task/*/comm tell the server's threads apart.
#pragma once

#include <pthread.h>

#include <string>

namespace maglev::server {

inline void name_this_thread(const std::string& name) {
  pthread_setname_np(pthread_self(), name.substr(0, 15).c_str());
}

}  // namespace maglev::server
