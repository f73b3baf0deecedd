// A whole experiment run in batch, as fast as the CPU allows: the command line, tests and
// grading. The same document and seed give the same trace as a real-time session.
#pragma once

#include "maglev/config/experiment.h"
#include "maglev/control/loop.h"
#include "maglev/sim/simulated_rig.h"

#include <memory>

namespace maglev::sim {

struct BatchRun {
  config::Experiment experiment;
  std::unique_ptr<SimulatedRig> rig;
  std::unique_ptr<control::Loop> loop;
  control::Metrics metrics;
};

// Parses (throws config::ConfigError), builds the simulated rig and runs the loop to the end.
BatchRun run_batch(const nlohmann::json& document, const config::ParseOptions& options = parse_options(),
                   const IntegratorOptions& integrator = {});

}  // namespace maglev::sim
