// One experiment as the server runs it: the parsed document, the simulated rig, the core's Loop,
// and live changes of the reference and of the controller's parameters applied at a sample.
// Real-time sessions and `POST /api/runs/{id}/replay` both use it, so a replay applies every
// change at the sample where the session applied it and reproduces the trace bit for bit.
#pragma once

#include "maglev/config/experiment.h"
#include "maglev/control/loop.h"
#include "maglev/sim/simulated_rig.h"
#include "maglev/server/store.h"

#include <memory>
#include <vector>

namespace maglev::server {

// A live change validated and built, not yet in effect (LiveRun::prepare_change): what the run
// records, and the new reference or controller.
struct PreparedChange {
  nlohmann::json recorded;   // {"kind": "reference", "reference": ...} or {"kind": "controller", ...}
  std::unique_ptr<control::Reference> reference;
  std::unique_ptr<control::Controller> controller;
};

class LiveRun {
 public:
  // The run of a parsed experiment on a plant made by whoever owns it (sim::make_simulated_rig
  // for the twin, the rig's RigDevice for a physical rig). Nothing is reserved or started: the
  // session reserves the trace once it is admitted (loop().reserve()), and the first step (or
  // the rig's thread) starts the loop.
  LiveRun(config::Experiment experiment, std::unique_ptr<control::Plant> plant);
  // Parses the document (throws config::ConfigError) and runs it on its simulated rig.
  static std::unique_ptr<LiveRun> on_twin(const nlohmann::json& document, const config::ParseOptions& options);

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

  // The two halves of apply_change, for a session whose loop runs on another thread (a rig's):
  // prepare_change validates and builds the change as from sample `at_sample` (the reference's
  // travel check starts there), on top of the changes prepared before it; it touches neither the
  // loop nor the plant. install_change puts it into effect from the loop's next sample, on the
  // thread that steps the loop. Changes are installed in the order they were prepared.
  PreparedChange prepare_change(const nlohmann::json& change, long at_sample);
  void install_change(PreparedChange&& change);

  // A change another loop applied (a rig station's, reported with the sample where it took
  // effect): what is in effect now, as status() shows it. The loop here is not touched.
  void note_applied(const nlohmann::json& recorded);

  // What is in effect now.
  const nlohmann::json& current_reference() const { return reference_json_; }
  const nlohmann::json& current_controller() const { return controller_json_; }

 private:
  config::Experiment experiment_;
  std::unique_ptr<control::Plant> plant_;
  std::unique_ptr<control::Loop> loop_;
  std::unique_ptr<control::Reference> reference_;     // after a change (else the experiment's)
  std::unique_ptr<control::Controller> controller_;   // after a change
  nlohmann::json reference_json_, controller_json_;     // in effect
  nlohmann::json accepted_reference_, accepted_controller_;   // after the last prepared change
};

// Re-runs a stored run in batch: the document with each recorded change applied at its sample,
// to `samples` samples (the stored run's count). Throws config::ConfigError for a document the
// current code refuses.
std::unique_ptr<LiveRun> replay_run(const nlohmann::json& document, const std::vector<RunChange>& changes,
                                    long samples);

// The trace rows [first, first + count) as TraceChunk data (row-major float64, little-endian).
TraceChunk trace_chunk(const control::Trace& trace, long first, long count);

}  // namespace maglev::server
