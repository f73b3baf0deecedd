// A 10 s experiment at 1 kHz on each preset with its paper controller, batch (as grading runs
// it): nanoseconds per sample (plant + controller + trace) and the multiple of real time.
// Also the integrator alternatives the simulated rig was chosen from, and the plain integration
// its speed-ups are measured against (BENCHMARKS.md).
#include "test_paths.h"
#include "maglev/sim/batch.h"

#include <benchmark/benchmark.h>

#include <algorithm>
#include <fstream>
#include <vector>

using namespace maglev;

namespace {

nlohmann::json example(const std::string& name) {
  std::ifstream f(std::string(MAGLEV_SOURCE_DIR) + "/examples/" + name);
  auto doc = nlohmann::json::parse(f);
  doc["duration_s"] = 10;
  return doc;
}

void run10s(benchmark::State& state, const std::string& name, sim::IntegratorOptions opt) {
  const auto doc = example(name);
  auto ex = config::parse_experiment(doc, sim::parse_options());
  long samples = 0;
  for (auto _ : state) {
    auto rig = sim::make_simulated_rig(ex, opt);
    control::Loop loop(*rig, *ex.controller, *ex.reference, ex.duration_s);
    loop.run();
    samples += loop.samples_done();
    benchmark::DoNotOptimize(loop.trace().rows());
  }
  // kIsRate divides by the elapsed time; kInvert turns samples per second into seconds per
  // sample, scaled here to nanoseconds.
  state.counters["ns_per_sample"] = benchmark::Counter(
      static_cast<double>(samples) * 1e-9, benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  // Simulated seconds per wall second.
  state.counters["x_real_time"] =
      benchmark::Counter(static_cast<double>(samples) * ex.sample_time_s, benchmark::Counter::kIsRate);
}

sim::IntegratorOptions rk4(int steps) {
  sim::IntegratorOptions o;
  o.steps_per_sample = steps;
  return o;
}
// The plain integration the speed-ups are measured against: always with rootfinding, ARKODE's
// serial N_Vector operations (the simulated rig before them; the same traces, bit for bit).
sim::IntegratorOptions plain(int steps) {
  sim::IntegratorOptions o = rk4(steps);
  o.root_free_first = false;
  o.small_vector_kernels = false;
  return o;
}
sim::IntegratorOptions adaptive(double rtol) {
  sim::IntegratorOptions o;
  o.method = sim::IntegratorOptions::Method::erk_adaptive;
  o.rtol = rtol;
  o.atol = rtol * 1e-3;
  return o;
}

// The least of the repetitions' means, beside Google Benchmark's mean and median: on a shared
// machine interference only adds time, so the minimum is the run least disturbed by it.
double min_of(const std::vector<double>& v) { return v.empty() ? 0.0 : *std::min_element(v.begin(), v.end()); }

}  // namespace

BENCHMARK_CAPTURE(run10s, cauca_table4_rk4, std::string("cauca_pd_table4.json"), rk4(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, ecp_switched_rk4, std::string("ecp_fl_switched.json"), rk4(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, quanser_cori_rk4, std::string("quanser_cori_steps.json"), rk4(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, quanser_crem_rk4, std::string("quanser_crem_steps.json"), rk4(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
// The same four runs with the plain integration.
BENCHMARK_CAPTURE(run10s, cauca_table4_rk4_plain, std::string("cauca_pd_table4.json"), plain(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, ecp_switched_rk4_plain, std::string("ecp_fl_switched.json"), plain(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, quanser_cori_rk4_plain, std::string("quanser_cori_steps.json"), plain(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, quanser_crem_rk4_plain, std::string("quanser_crem_steps.json"), plain(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
// A run that keeps hitting the stops (PD Table 3 swings between them): the samples with a
// contact are integrated twice (without, then with rootfinding), the worst case of the scheme.
BENCHMARK_CAPTURE(run10s, cauca_table3_contacts_rk4, std::string("cauca_pd_table3.json"), rk4(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, cauca_table3_contacts_rk4_plain, std::string("cauca_pd_table3.json"), plain(1))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
// The alternatives, on the quanser CORi run.
BENCHMARK_CAPTURE(run10s, quanser_cori_rk4_x4, std::string("quanser_cori_steps.json"), rk4(4))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, quanser_cori_erk_adaptive_1e6, std::string("quanser_cori_steps.json"), adaptive(1e-6))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);
BENCHMARK_CAPTURE(run10s, quanser_cori_erk_adaptive_1e9, std::string("quanser_cori_steps.json"), adaptive(1e-9))->Unit(benchmark::kMillisecond)->ComputeStatistics("min", min_of);

BENCHMARK_MAIN();
