// maglev-rig-emulator: a rig on a pseudo-terminal (see maglev/rig/emulator.h and docs/rig.md).
#include "maglev/config/experiment.h"
#include "maglev/rig/emulator.h"

#include <csignal>
#include <cstdio>
#include <exception>
#include <iostream>

#include <signal.h>
#include <time.h>

int main(int argc, char** argv) {
  maglev::rig::EmulatorOptions options;
  try {
    options = maglev::rig::parse_emulator_arguments(argc, argv);
  } catch (const std::invalid_argument& e) {
    if (e.what() == maglev::rig::emulator_usage()) {   // --help
      std::cout << e.what();
      return 0;
    }
    std::cerr << "maglev-rig-emulator: " << e.what();
    return 2;
  }
  // SIGTERM/SIGINT are taken synchronously by this thread; the emulator's threads, started
  // after, inherit the blocked mask.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGTERM);
  sigaddset(&set, SIGINT);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  std::signal(SIGPIPE, SIG_IGN);
  try {
    maglev::rig::Emulator emulator(std::move(options));
    std::cout << "pty: " << emulator.pty_path() << std::endl;
    emulator.start();
    int signal_seen = 0;
    while (!emulator.finished()) {
      timespec timeout{0, 20'000'000};
      const int s = sigtimedwait(&set, nullptr, &timeout);
      if (s == SIGTERM || s == SIGINT) {
        signal_seen = s;
        break;
      }
    }
    emulator.stop();
    std::cerr << emulator.status_line()
              << (signal_seen ? (signal_seen == SIGTERM ? " (SIGTERM)" : " (SIGINT)") : " (disconnected)") << std::endl;
    return 0;
  } catch (const maglev::config::ConfigError& e) {
    std::cerr << "maglev-rig-emulator: " << e.what() << std::endl;
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "maglev-rig-emulator: " << e.what() << std::endl;
    return 1;
  }
}
