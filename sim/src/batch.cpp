// Batch runs of experiment documents on the simulated rig.
#include "maglev/sim/batch.h"

namespace maglev::sim {

BatchRun run_batch(const nlohmann::json& document, const config::ParseOptions& options,
                   const IntegratorOptions& integrator) {
  BatchRun r;
  r.experiment = config::parse_experiment(document, options);
  r.rig = make_simulated_rig(r.experiment, integrator);
  r.loop = std::make_unique<control::Loop>(*r.rig, *r.experiment.controller, *r.experiment.reference,
                                           r.experiment.duration_s);
  r.loop->run();
  r.metrics = r.loop->metrics(r.experiment.metrics_options);
  return r;
}

}  // namespace maglev::sim
