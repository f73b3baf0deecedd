// Open-loop command profile for identification experiments.
#include "maglev/control/open_loop.h"

namespace maglev::control {

OpenLoopController::OpenLoopController(std::unique_ptr<Reference> profile, double sample_time_s,
                                       double output_min, double output_max)
    : Controller(sample_time_s, output_min, output_max), profile_(std::move(profile)) {
  if (!profile_) throw ParameterError("profile: an open-loop controller needs a command profile");
}

Command OpenLoopController::step(const Measurement&, double) {
  const double t = static_cast<double>(k_) * sample_time_s();
  ++k_;
  return finish(profile_->value(t));
}

}  // namespace maglev::control
