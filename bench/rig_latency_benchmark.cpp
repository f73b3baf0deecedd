// The rig path's latency: a PD loop (examples/cauca_pd_table4.json) through RigPlant at 1 kHz
// against maglev-rig-emulator on a pseudo-terminal (in-process: its tick and reader threads
// share the machine with the server side, as on a lab PC), for --duration-s seconds (default 60).
// Prints p50, p99 and max of sample-in → command-out latency (a SAMPLE's last byte decoded on
// the link's reader thread → the write of the COMMAND answering it returned), missed samples,
// and the emulator's late ticks and late commands. Plain main: the figure is a distribution of
// one long run, not a repeated micro-benchmark.
//
//   rig_latency_benchmark [--duration-s 60] [--timeout-ms 5] [--watchdog-ms 50] [--no-realtime]
//                         [--through-station [--uplink-delay-ms 100]]
// (--through-station: the run is a rig station's session (server/station_runner.h), as
// `maglev-lab rig-station` runs it: started by a start message, its loop on the rig's thread,
// every sample and event spooled to SQLite and sent up a link whose "server" acknowledges each
// message --uplink-delay-ms later. The latency is the station's rig path, whatever the uplink's.)
// (--timeout-ms: the driver's missing-sample timeout, default its own; --watchdog-ms: the
// emulated rig's command watchdog. A loaded machine that stalls the pty for longer than these
// ends the run with a RigFault, which the benchmark reports with the samples done so far.)
// (--no-realtime: the emulator's and the driver's threads at the normal policy; the link's
// reader thread still asks for SCHED_FIFO)
#include "test_paths.h"
#include "maglev/config/experiment.h"
#include "maglev/control/loop.h"
#include "maglev/rig/emulator.h"
#include "maglev/rig/rig_plant.h"
#include "maglev/rig/serial_link.h"
#include "maglev/server/station_runner.h"
#include "maglev/sim/simulated_rig.h"

#include <nlohmann/json.hpp>

#include <atomic>
#include <chrono>
#include <deque>
#include <filesystem>
#include <mutex>
#include <optional>
#include <thread>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>

namespace {

// The same run as a rig station's session, its uplink acknowledging every message after
// uplink_delay_ms (a thread plays the server).
int station_run(maglev::rig::Emulator& emulator, nlohmann::json doc, double duration_s, double timeout_ms, bool realtime,
                double uplink_delay_ms) {
  using namespace maglev;
  using clock = std::chrono::steady_clock;
  const std::string spool = "/tmp/rig-latency-station-" + std::to_string(getpid()) + ".sqlite";
  rig::RigConfig cfg;
  cfg.id = "bench";
  cfg.device = emulator.pty_path();
  cfg.preset = doc["plant"]["preset"];
  server::StationRunnerOptions o;
  o.spool = spool;
  o.realtime_priority = realtime ? 10 : 0;
  if (timeout_ms > 0) o.sample_timeout_periods = timeout_ms * 1e-3 / doc["sample_time_s"].get<double>();
  o.log = [](const std::string& line) { std::fprintf(stderr, "station: %s\n", line.c_str()); };
  server::StationRunner station({cfg}, o);
  std::mutex mutex;
  std::deque<std::pair<clock::time_point, std::string>> up;   // what the "server" received
  std::atomic<bool> ended{false}, stop{false};
  std::atomic<long> messages{0};
  station.link_up([&](std::string text) {
    std::lock_guard lock(mutex);
    up.emplace_back(clock::now() + std::chrono::microseconds(static_cast<long>(uplink_delay_ms * 1000)), std::move(text));
  });
  std::thread server([&] {
    while (!stop) {
      std::optional<std::string> m;
      {
        std::lock_guard lock(mutex);
        if (!up.empty() && up.front().first <= clock::now()) {
          m = std::move(up.front().second);
          up.pop_front();
        }
      }
      if (!m) {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        continue;
      }
      ++messages;
      const auto j = nlohmann::json::parse(*m);
      if (j.contains("seq")) station.on_message(nlohmann::json{{"type", "ack"}, {"seq", j["seq"]}}.dump());
      if (j["type"] == "ended") ended = true;
    }
  });
  for (int i = 0; i < 300 && station.rigs_message()["rigs"][0]["state"] != "online"; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  std::printf("rig latency benchmark through a rig station: PD (Table 4) at %.0f Hz for %.0f s over %s, uplink %.0f ms each way\n",
              1.0 / doc["sample_time_s"].get<double>(), duration_s, emulator.pty_path().c_str(), uplink_delay_ms);
  station.on_message(nlohmann::json{{"type", "start"}, {"run", 1}, {"session", "bench"}, {"rig", "bench"}, {"document", doc}}.dump());
  const auto t0 = clock::now();
  while (!ended && clock::now() - t0 < std::chrono::duration<double>(duration_s + 30)) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  for (int i = 0; i < 100 && station.spooled() > 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  stop = true;
  server.join();
  const auto lat = station.last_latency("bench");
  const long spooled = static_cast<long>(station.spooled());
  station.shutdown();
  std::filesystem::remove(spool);
  std::filesystem::remove(spool + "-wal");
  std::filesystem::remove(spool + "-shm");
  const rig::EmulatorStats es = emulator.stats();
  if (lat.is_null()) {
    std::printf("the run did not end\n");
    return 1;
  }
  std::printf("samples: %ld commands received by the rig; %ld messages up the link, %ld left in the spool\n",
              es.commands_received, messages.load(), spooled);
  std::printf("sample-in -> command-out latency: p50 %.1f us, p99 %.1f us, max %.1f us, mean %.1f us (%ld samples)\n",
              lat["p50_s"].get<double>() * 1e6, lat["p99_s"].get<double>() * 1e6, lat["max_s"].get<double>() * 1e6,
              lat["mean_s"].get<double>() * 1e6, lat["count"].get<long>());
  std::printf("emulator: %ld ticks, %ld late ticks, %ld ticks without the previous sample's command (late commands)\n",
              es.ticks, es.late_ticks, es.stale_ticks);
  std::printf("p99 target < 500 us: %s\n", lat["p99_s"].get<double>() < 500e-6 ? "met" : "NOT met");
  emulator.stop();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace maglev;
  double duration_s = 60.0;
  double timeout_ms = 0.0;   // 0: the driver's default (3 sample periods, at least 5 ms)
  bool realtime = true;
  int watchdog_ms = 50;
  bool through_station = false;
  double uplink_delay_ms = 100.0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--duration-s" && i + 1 < argc) duration_s = std::atof(argv[++i]);
    else if (a == "--timeout-ms" && i + 1 < argc) timeout_ms = std::atof(argv[++i]);
    else if (a == "--no-realtime") realtime = false;
    else if (a == "--watchdog-ms" && i + 1 < argc) watchdog_ms = std::atoi(argv[++i]);
    else if (a == "--through-station") through_station = true;
    else if (a == "--uplink-delay-ms" && i + 1 < argc) uplink_delay_ms = std::atof(argv[++i]);
    else {
      std::fprintf(stderr, "usage: rig_latency_benchmark [--duration-s 60] [--timeout-ms 5] [--watchdog-ms 50] [--no-realtime]\n"
                           "                             [--through-station [--uplink-delay-ms 100]]\n");
      return 2;
    }
  }
  if (!(duration_s > 0)) {
    std::fprintf(stderr, "--duration-s must be > 0\n");
    return 2;
  }
  std::ifstream in(std::string(MAGLEV_SOURCE_DIR) + "/examples/cauca_pd_table4.json");
  std::stringstream ss;
  ss << in.rdbuf();
  nlohmann::json doc = nlohmann::json::parse(ss.str());
  doc["duration_s"] = duration_s;

  rig::EmulatorOptions eo;
  eo.document = doc;
  eo.rig_id = "bench";
  eo.realtime_priority = realtime;
  eo.watchdog_ms = watchdog_ms;
  rig::Emulator emulator(eo);
  emulator.start();
  if (through_station) return station_run(emulator, doc, duration_s, timeout_ms, realtime, uplink_delay_ms);

  rig::SerialLink link(emulator.pty_path(), 115200);
  const rig::RigHello hello = rig::handshake(link);
  rig::RigConfig cfg;
  cfg.id = "bench";
  cfg.device = emulator.pty_path();
  cfg.preset = hello.preset;
  config::Experiment ex = config::parse_experiment(doc, sim::parse_options());
  rig::RigPlantOptions po;
  if (timeout_ms > 0)
    po.missing_sample_timeout = std::chrono::duration_cast<rig::Clock::duration>(
        std::chrono::duration<double, std::milli>(timeout_ms));
  po.latency_reserve = static_cast<size_t>(duration_s * 1000.0) + 16;
  rig::RigPlant plant(link, hello, cfg, ex.sample_time_s, po);
  const bool rt = realtime && rig::set_realtime_priority(10);   // the driver thread, as a session thread would
  control::Loop loop(plant, *ex.controller, *ex.reference, ex.duration_s);

  std::printf("rig latency benchmark: %s PD (Table 4) at %.0f Hz for %.0f s over %s (missing-sample timeout %.1f ms, driver thread %s)\n",
              hello.preset.c_str(), 1.0 / ex.sample_time_s, duration_s, emulator.pty_path().c_str(),
              std::chrono::duration<double, std::milli>(plant.missing_sample_timeout()).count(),
              rt ? "SCHED_FIFO 10" : "normal policy (SCHED_FIFO refused)");
  std::string fault;
  try {
    loop.run();
    plant.safe();
  } catch (const rig::RigFault& f) {
    fault = std::string(rig::fault_kind_name(f.kind())) + ": " + f.what();
  }
  const rig::LatencySummary s = plant.latency_summary();
  const rig::LatencySummary w = plant.write_time_summary();
  const rig::EmulatorStats es = emulator.stats();
  const rig::LinkCounters lc = link.counters();
  const long expected = loop.samples_total();
  const long missed = expected + 1 - plant.samples_received();
  std::printf("samples: %ld of %ld answered (%ld missed)%s\n", plant.commands_sent(), expected, missed,
              fault.empty() ? "" : " -- the run ended early");
  std::printf("sample-in -> command-out latency: p50 %.1f us, p99 %.1f us, max %.1f us, mean %.1f us (%zu samples)\n",
              s.p50_s * 1e6, s.p99_s * 1e6, s.max_s * 1e6, s.mean_s * 1e6, s.count);
  std::printf("  of which the COMMAND's write(2): p50 %.1f us, p99 %.1f us, max %.1f us\n", w.p50_s * 1e6,
              w.p99_s * 1e6, w.max_s * 1e6);
  {   // where the worst samples were
    const auto lat = plant.latencies_s();
    int shown = 0;
    for (size_t k = 0; k < lat.size() && shown < 5; ++k)
      if (lat[k] > 2e-3) {
        std::printf("  sample %zu: %.1f us (write %.1f us)\n", k, lat[k] * 1e6, plant.write_times_s()[k] * 1e6);
        ++shown;
      }
  }
  std::printf("emulator: %ld ticks, %ld late ticks (> half a period; max lateness %.0f us), %ld re-anchored, "
              "%ld ticks without the previous sample's command (late commands)\n",
              es.ticks, es.late_ticks, es.max_tick_lateness_s * 1e6, es.reanchors, es.stale_ticks);
  std::printf("link: %llu frames ok, %llu crc + %llu framing errors, %llu bytes discarded\n",
              static_cast<unsigned long long>(lc.frames_ok), static_cast<unsigned long long>(lc.crc_errors),
              static_cast<unsigned long long>(lc.framing_errors), static_cast<unsigned long long>(lc.bytes_discarded));
  if (!fault.empty()) std::printf("fault: %s\n", fault.c_str());
  std::printf("p99 target < 500 us: %s\n", s.p99_s < 500e-6 ? "met" : "NOT met");
  emulator.stop();
  return fault.empty() ? 0 : 1;
}
