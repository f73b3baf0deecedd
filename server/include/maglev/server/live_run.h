// One experiment as the server runs it: the parsed document, the simulated rig, the core's Loop,
// and live changes of the reference and of the controller's parameters applied at a sample.
// Real-time sessions and `POST /api/runs/{id}/replay` both use it, so a replay applies every
// change at the sample where the session applied it and reproduces the trace bit for bit.
#pragma once

#include "maglev/config/experiment.h"
#include "maglev/control/loop.h"
#include "maglev/sim/simulated_rig.h"
#include "maglev/server/store.h"

#include <functional>
#include <memory>
#include <vector>

namespace maglev::server {

class LiveRun {
 public:
  // Parses the document (throws config::ConfigError) and builds the simulated rig and the loop;
  // the loop is started (the first measurement taken) but no sample is stepped.
  LiveRun(const nlohmann::json& document, const config::ParseOptions& options);
  // The same on another plant (a physical rig's driver), built from the parsed experiment by
  // make_plant. The loop is not started: whoever owns the plant's device calls loop().start().
  LiveRun(const nlohmann::json& document, const config::ParseOptions& options,
          const std::function<std::unique_ptr<control::Plant>(const config::Experiment&)>& make_plant);

  const config::Experiment& experiment() const { return experiment_; }
  control::Loop& loop() { return *loop_; }
  const control::Loop& loop() const { return *loop_; }
  const control::Plant& plant() const { return *plant_; }
  control::Plant& plant() { return *plant_; }

  // A live change, effective from the next sample (loop().samples_done()):
  //   {"reference": {...}}   merged into the current reference (a different "type" replaces it)
  //   {"controller": {"parameters": {...}}}   merged into the current controller's parameters
  //                                           (same law; its internal state starts afresh)
  // Validated whole before anything changes; throws config::ConfigError with paths under
  // "reference" or "controller". Returns what is recorded in the run:
  //   {"kind": "reference", "reference": <expanded>} or {"kind": "controller", "controller": <expanded>}.
  nlohmann::json apply_change(const nlohmann::json& change);

  const nlohmann::json& current_reference() const { return reference_json_; }
  const nlohmann::json& current_controller() const { return controller_json_; }

 private:
  config::Experiment experiment_;
  std::unique_ptr<control::Plant> plant_;
  std::unique_ptr<control::Loop> loop_;
  std::unique_ptr<control::Reference> reference_;     // after a change (else the experiment's)
  std::unique_ptr<control::Controller> controller_;   // after a change
  nlohmann::json reference_json_, controller_json_;
};

// Re-runs a stored run in batch: the document with each recorded change applied at its sample,
// to `samples` samples (the stored run's count). Throws config::ConfigError for a document the
// current code refuses.
std::unique_ptr<LiveRun> replay_run(const nlohmann::json& document, const std::vector<RunChange>& changes,
                                    long samples);

// The trace rows [first, first + count) as TraceChunk data (row-major float64, little-endian).
TraceChunk trace_chunk(const control::Trace& trace, long first, long count);

}  // namespace maglev::server
