// A 10 s experiment at 1 kHz on each preset with its paper controller, batch (as grading runs
// it): nanoseconds per sample (plant + controller + trace) and the multiple of real time.
// Also the integrator alternatives the simulated rig was chosen from (BENCHMARKS.md).
#include "maglev/sim/batch.h"

#include <benchmark/benchmark.h>

#include <fstream>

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
sim::IntegratorOptions adaptive(double rtol) {
  sim::IntegratorOptions o;
  o.method = sim::IntegratorOptions::Method::erk_adaptive;
  o.rtol = rtol;
  o.atol = rtol * 1e-3;
  return o;
}

}  // namespace

BENCHMARK_CAPTURE(run10s, cauca_table4_rk4, std::string("cauca_pd_table4.json"), rk4(1))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(run10s, ecp_switched_rk4, std::string("ecp_fl_switched.json"), rk4(1))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(run10s, quanser_cori_rk4, std::string("quanser_cori_steps.json"), rk4(1))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(run10s, quanser_crem_rk4, std::string("quanser_crem_steps.json"), rk4(1))->Unit(benchmark::kMillisecond);
// The alternatives, on the quanser CORi run.
BENCHMARK_CAPTURE(run10s, quanser_cori_rk4_x4, std::string("quanser_cori_steps.json"), rk4(4))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(run10s, quanser_cori_erk_adaptive_1e6, std::string("quanser_cori_steps.json"), adaptive(1e-6))->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(run10s, quanser_cori_erk_adaptive_1e9, std::string("quanser_cori_steps.json"), adaptive(1e-9))->Unit(benchmark::kMillisecond);

BENCHMARK_MAIN();
