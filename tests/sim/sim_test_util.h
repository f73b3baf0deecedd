// Helpers for the simulated-rig tests: run an example document as `maglev-lab simulate` does.
#pragma once

#include "test_paths.h"
#include "maglev/config/experiment.h"
#include "maglev/control/loop.h"
#include "maglev/sim/simulated_rig.h"

#include <fstream>
#include <memory>
#include <string>

namespace maglev::test {

struct Run {
  config::Experiment ex;
  std::unique_ptr<sim::SimulatedRig> rig;
  std::unique_ptr<control::Loop> loop;
  control::Metrics metrics;
  std::span<const double> col(const char* name) const { return loop->trace().column(name); }
  // max |column − value| over t ≥ t0
  double worst_after(const char* name, double value, double t0) const {
    const auto t = col("t_s");
    const auto y = col(name);
    double w = 0;
    for (size_t k = 0; k < t.size(); ++k)
      if (t[k] >= t0) w = std::max(w, std::abs(y[k] - value));
    return w;
  }
};

inline config::json example(const std::string& name) {
  std::ifstream f(std::string(MAGLEV_SOURCE_DIR) + "/examples/" + name);
  return config::json::parse(f);
}

inline std::unique_ptr<Run> run(const config::json& doc, const sim::IntegratorOptions& opt = {}) {
  auto r = std::make_unique<Run>();
  r->ex = config::parse_experiment(doc, sim::parse_options());
  r->rig = sim::make_simulated_rig(r->ex, opt);
  r->loop = std::make_unique<control::Loop>(*r->rig, *r->ex.controller, *r->ex.reference, r->ex.duration_s);
  r->loop->run();
  r->metrics = r->loop->metrics(r->ex.metrics_options);
  return r;
}

}  // namespace maglev::test
