// The store on a file database (WAL, synchronous = NORMAL, as the server opens it):
//   BM_SaveRun10s/0      saving a 10 s, 1 kHz run: create_run + 10 append_trace_chunk of
//                        1,000 rows x 8 columns + finish_run (what a session's writer does);
//   BM_SaveRun10s/1      the same on PostgreSQL (MAGLEV_BENCH_POSTGRESQL, a maintenance
//                        database's URL: a fresh database is made on its server).
//   BM_ListRuns*         the first page (limit 50) of list_runs with 100,000 stored runs of 200
//                        owners: one owner sorted by started_at (a student's list), and every
//                        owner sorted by a metric (the instructor's view); mean, p50 and p99
//                        of the individual calls are reported as counters (microseconds).
// The 100,000-run database is populated once through the Store (create_run + finish_run with
// metrics, so that metric sorts have values) and cached in /tmp keyed by the schema version:
// /tmp/maglev-store-bench-v<schema>-100000.sqlite (delete it to populate again).
#include "test_paths.h"
#include "maglev/server/store.h"

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

using namespace maglev::server;
namespace fs = std::filesystem;

namespace {

const std::string kMigrations = std::string(MAGLEV_SOURCE_DIR) + "/migrations";
constexpr int kRuns = 100000;
constexpr int kOwners = 200;

nlohmann::json example_document() {
  std::ifstream f(std::string(MAGLEV_SOURCE_DIR) + "/examples/quanser_cori_steps.json");
  auto doc = nlohmann::json::parse(f);
  doc["duration_s"] = 10;
  return doc;
}

const std::vector<std::string> kColumns = {"t", "reference_m", "gap_m", "current_A", "command", "u_raw", "saturated",
                                           "estimate_m"};

RunStart run_start(std::int64_t owner, const nlohmann::json& doc, std::int64_t started_at_ms) {
  RunStart rs;
  rs.owner_id = owner;
  rs.document = doc;
  rs.preset = "quanser-maglev";
  rs.controller_type = "lqr-integral-observer";
  rs.rig = "sim:quanser-maglev";
  rs.sample_time_s = 0.001;
  rs.samples_planned = 10000;
  rs.columns = kColumns;
  rs.started_at_ms = started_at_ms;
  rs.software_version = "bench";
  return rs;
}

nlohmann::json metrics_json(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(0.0, 1.0);
  return {{"mae_m", 1e-4 * u(rng)},         {"rmse_m", 2e-4 * u(rng)},      {"error_std_m", 1e-4 * u(rng)},
          {"command_rms", 5.0 * u(rng)},    {"iae", 1e-3 * u(rng)},          {"ise", 1e-7 * u(rng)},
          {"itae", 1e-2 * u(rng)},          {"overshoot_pct", 20.0 * u(rng)}, {"rise_time_s", 0.2 * u(rng)},
          {"settling_time_s", 2.0 * u(rng)}, {"steady_state_error_m", 1e-5 * u(rng)},
          {"saturation_fraction", 0.1 * u(rng)}, {"contact_events", 0},     {"slip_events", 0},
          {"current_estimate_mae_A", 0.01 * u(rng)}};
}

std::string temp_dir() {
  char tmpl[] = "/tmp/maglev-store-bench-XXXXXX";
  const char* d = mkdtemp(tmpl);
  if (!d) throw std::runtime_error("mkdtemp failed");
  return d;
}

// ------------------------------------------------------------------------------ saving a run
// The database of BM_SaveRun10s: SQLite in a fresh file, or (the benchmark's argument 1) a fresh
// PostgreSQL database on the server of MAGLEV_BENCH_POSTGRESQL (a postgresql:// URL of a
// maintenance database, bench/cluster_ab.sh); skipped without it.
std::string save_database(benchmark::State& state, const std::string& dir, std::string* drop) {
  if (state.range(0) == 0) return dir + "/save.sqlite";
  const char* url = std::getenv("MAGLEV_BENCH_POSTGRESQL");
  if (url == nullptr || *url == '\0') return "";
  const std::string name = "bench_save_" + std::to_string(::getpid());
  const std::string base(url);
  const std::string psql = "psql -q '" + base + "' -c ";
  if (std::system((psql + "'DROP DATABASE IF EXISTS " + name + "' -c 'CREATE DATABASE " + name + "' >/dev/null").c_str()) != 0)
    return "";
  *drop = psql + "'DROP DATABASE IF EXISTS " + name + " WITH (FORCE)' >/dev/null";
  return base.substr(0, base.rfind('/') + 1) + name;
}

void BM_SaveRun10s(benchmark::State& state) {
  const std::string dir = temp_dir();
  std::string drop;
  const std::string database = save_database(state, dir, &drop);
  if (database.empty()) {
    state.SkipWithError("no PostgreSQL: set MAGLEV_BENCH_POSTGRESQL (bench/cluster_ab.sh)");
    fs::remove_all(dir);
    return;
  }
  state.SetLabel(state.range(0) == 0 ? "SQLite" : "PostgreSQL");
  {
    auto store = open_store(database, kMigrations);
    const auto owner = store->create_user("bench", Role::student, "x", 0);
    const auto doc = example_document();
    std::mt19937_64 rng(1);
    // 1,000 rows x 8 columns of plausible values (the content does not matter to SQLite)
    std::vector<double> values(1000 * kColumns.size());
    for (size_t i = 0; i < values.size(); ++i) values[i] = 0.009 + 1e-6 * static_cast<double>(i % 977);
    std::vector<TraceChunk> chunks(10);
    for (int c = 0; c < 10; ++c) {
      chunks[static_cast<size_t>(c)].first_sample = c * 1000;
      chunks[static_cast<size_t>(c)].sample_count = 1000;
      chunks[static_cast<size_t>(c)].data.resize(values.size() * 8);
      std::memcpy(chunks[static_cast<size_t>(c)].data.data(), values.data(), values.size() * 8);
    }
    std::int64_t runs = 0;
    for (auto _ : state) {
      const auto id = store->create_run(run_start(owner, doc, 1'700'000'000'000 + runs));
      for (const auto& ch : chunks) store->append_trace_chunk(id, ch);
      RunFinish f{"completed", "", metrics_json(rng), 10000, 0, 1'700'000'000'000 + runs + 10000};
      store->finish_run(id, f);
      ++runs;
    }
    state.SetBytesProcessed(runs * 10 * static_cast<std::int64_t>(chunks[0].data.size()));
    state.counters["runs"] = static_cast<double>(runs);
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
  if (!drop.empty() && std::system(drop.c_str()) != 0) std::fprintf(stderr, "store_benchmark: could not drop the database\n");
}
BENCHMARK(BM_SaveRun10s)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->MinTime(3.0)->UseRealTime();

// ------------------------------------------------------------------------------ listing runs
struct Populated {
  std::unique_ptr<Store> store;
  std::vector<std::int64_t> owners;
  double populate_s = 0.0;   // 0 when the cached file was used
  std::string path;
};

Populated& populated() {
  static Populated p = [] {
    Populated out;
    const int version = latest_migration(kMigrations);
    out.path = "/tmp/maglev-store-bench-v" + std::to_string(version) + "-" + std::to_string(kRuns) + ".sqlite";
    if (!fs::exists(out.path)) {
      const std::string tmp = out.path + ".part";
      for (const char* suffix : {"", "-wal", "-shm"}) fs::remove(tmp + suffix);
      const auto t0 = std::chrono::steady_clock::now();
      {
        auto store = open_sqlite_store(tmp, kMigrations);
        std::vector<std::int64_t> owners;
        store->create_user("instructor", Role::instructor, "x", 0);
        for (int i = 0; i < kOwners; ++i)
          owners.push_back(store->create_user("student" + std::to_string(i), Role::student, "x", 0));
        auto doc = example_document();
        std::mt19937_64 rng(42);
        const std::int64_t t_first = 1'735'689'600'000;   // 2025-01-01, runs spread over a year
        const char* outcomes[] = {"completed", "completed", "completed", "completed", "completed",
                                  "completed", "completed", "stopped",   "stopped",   "fault"};
        for (int i = 0; i < kRuns; ++i) {
          const auto owner = owners[rng() % owners.size()];
          const std::int64_t started = t_first + static_cast<std::int64_t>(rng() % (365ull * 86'400'000ull));
          const auto id = store->create_run(run_start(owner, doc, started));
          RunFinish f{outcomes[rng() % 10], "", metrics_json(rng), 10000, 0, started + 10000};
          store->finish_run(id, f);
          if ((i + 1) % 10000 == 0) {
            std::fprintf(stderr, "store_benchmark: populated %d runs (%.0f s)\n", i + 1,
                         std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
          }
        }
      }
      out.populate_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::fprintf(stderr, "store_benchmark: %d runs populated through the Store in %.1f s (%.0f us per run)\n", kRuns,
                   out.populate_s, out.populate_s / kRuns * 1e6);
      // the store closed: the WAL is checkpointed into the main file
      for (const char* suffix : {"-wal", "-shm"}) fs::remove(tmp + suffix);
      fs::rename(tmp, out.path);
    }
    out.store = open_sqlite_store(out.path, kMigrations);
    for (const auto& u : out.store->list_users())
      if (u.role == Role::student) out.owners.push_back(u.id);
    return out;
  }();
  return p;
}

void report(benchmark::State& state, std::vector<double>& us, std::int64_t total) {
  if (us.empty()) return;
  double sum = 0;
  for (double x : us) sum += x;
  std::sort(us.begin(), us.end());
  auto q = [&](double f) { return us[std::min(us.size() - 1, static_cast<size_t>(std::ceil(f * static_cast<double>(us.size()))) - 1)]; };
  state.counters["mean_us"] = sum / static_cast<double>(us.size());
  state.counters["p50_us"] = q(0.50);
  state.counters["p99_us"] = q(0.99);
  state.counters["max_us"] = us.back();
  state.counters["calls"] = static_cast<double>(us.size());
  state.counters["total"] = static_cast<double>(total);
  if (populated().populate_s > 0) state.counters["populate_s"] = populated().populate_s;
}

void list_runs_bench(benchmark::State& state, bool per_owner, const std::string& sort) {
  auto& p = populated();
  std::vector<double> us;
  std::int64_t total = 0;
  size_t k = 0;
  for (auto _ : state) {
    RunQuery q;
    if (per_owner) q.owner_id = p.owners[k++ % p.owners.size()];
    q.sort = sort;
    q.limit = 50;
    const auto t0 = std::chrono::steady_clock::now();
    auto page = p.store->list_runs(q);
    us.push_back(std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count());
    total = page.total;
    if (page.runs.size() != 50) state.SkipWithError("the page is not full");
    benchmark::DoNotOptimize(page);
  }
  report(state, us, total);
}

void BM_ListRunsOwnerByStarted(benchmark::State& state) { list_runs_bench(state, true, "started_at"); }
void BM_ListRunsAllByIae(benchmark::State& state) { list_runs_bench(state, false, "iae"); }
void BM_ListRunsAllByStarted(benchmark::State& state) { list_runs_bench(state, false, "started_at"); }
void BM_ListRunsOwnerBySettling(benchmark::State& state) { list_runs_bench(state, true, "settling_time_s"); }

BENCHMARK(BM_ListRunsOwnerByStarted)->Unit(benchmark::kMicrosecond)->MinTime(2.0)->UseRealTime();
BENCHMARK(BM_ListRunsAllByIae)->Unit(benchmark::kMicrosecond)->MinTime(2.0)->UseRealTime();
BENCHMARK(BM_ListRunsAllByStarted)->Unit(benchmark::kMicrosecond)->MinTime(2.0)->UseRealTime();
BENCHMARK(BM_ListRunsOwnerBySettling)->Unit(benchmark::kMicrosecond)->MinTime(2.0)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
