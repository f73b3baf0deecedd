// Grading speed (issue 7): 100 submissions × 5 plants (nominal + 4 hidden variants) × a 10 s
// experiment on cauca-lowcost (10,000 samples of 1 ms per run, 500 runs), graded by
// grade_batch on every core. Target: at most 10 s on the 2-core lab machine.
//   build/release/bench/grading_benchmark                      # all cores
//   build/release/bench/grading_benchmark --benchmark_filter=/1/   # one thread, for the scaling
#include "maglev/grading/batch.h"

#include <benchmark/benchmark.h>

#include <chrono>
#include <string>
#include <thread>

using maglev::grading::json;

namespace {

json assignment_spec() {
  json hidden = json::array();
  for (int k = 1; k <= 4; ++k)
    hidden.push_back({{"seed", k},
                      {"variations", {{"mass_kg", 0.05}, {"force_constant_N_m2_A2", 0.05}}},
                      {"parameters", {{"noise_std_m", 2e-6 * k}}}});
  return {{"name", "benchmark: PD from the floor, 10 s"},
          {"preset", "cauca-lowcost"},
          {"plant", {{"initial_state", {{"gap_m", 0.008}}}}},
          {"reference", {{"type", "constant"}, {"value_m", 0.005}}},
          {"duration_s", 10},
          {"allowed_controller_types", {"pd", "pid"}},
          {"rubric", json::array({
              {{"metric", "settling_time_s"}, {"comparison", "at_most"}, {"bound", 1.0}, {"points", 30}},
              {{"metric", "overshoot_pct"}, {"comparison", "at_most"}, {"bound", 10}, {"points", 20}},
              {{"metric", "steady_state_error_m"}, {"comparison", "abs_at_most"}, {"bound", 1e-4}, {"points", 50}}})},
          {"hidden_plants", hidden}};
}

// 100 students' PDs: the paper's Table 4 with the gains detuned by up to ±4 %.
std::vector<json> submissions() {
  std::vector<json> s;
  for (int k = 0; k < 100; ++k) {
    const double f = 1.0 + 0.04 * (k % 10 - 4.5) / 4.5;
    const double g = 1.0 + 0.04 * (k / 10 - 4.5) / 4.5;
    s.push_back({{"type", "pd"}, {"from_paper", "table-4"}, {"parameters", {{"Kp", -0.643 * f}, {"Td_s", 0.079 * g}}}});
  }
  return s;
}

void BM_Grade100x5x10s(benchmark::State& state) {
  const auto assignment = maglev::grading::parse_assignment(assignment_spec());
  const auto subs = submissions();
  maglev::grading::BatchOptions options;
  options.threads = static_cast<unsigned>(state.range(0));
  size_t runs = 0;
  double points = 0, seconds = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto batch = maglev::grading::grade_batch(assignment, subs, options);
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::string refused;
    for (const auto& e : batch) {
      if (!e.grade) {
        refused = e.error.dump();
        continue;
      }
      runs += e.grade->plants.size();
      points += e.grade->points_earned;
    }
    benchmark::DoNotOptimize(points);
    if (!refused.empty()) {   // a benchmark of refusals would measure nothing
      state.SkipWithError(refused.c_str());
      break;
    }
  }
  state.counters["runs"] = benchmark::Counter(static_cast<double>(runs), benchmark::Counter::kAvgIterations);
  state.counters["mean_points"] = benchmark::Counter(points / 100.0, benchmark::Counter::kAvgIterations);
  state.counters["threads"] = options.threads ? options.threads : std::max(1u, std::thread::hardware_concurrency());
  // wall time per simulated sample over the whole batch (all threads together)
  state.counters["us_per_sample"] = runs ? seconds * 1e6 / (static_cast<double>(runs) * 10000.0) : 0.0;
}

}  // namespace

// 0 = every core (std::thread::hardware_concurrency()).
BENCHMARK(BM_Grade100x5x10s)->Arg(0)->Arg(1)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

BENCHMARK_MAIN();
