// The Controller base: sample time, output range and the clamp shared by every law.
#include "maglev/control/controller.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace maglev::control {

Controller::Controller(double sample_time_s, double output_min, double output_max)
    : sample_time_s_(sample_time_s), output_min_(output_min), output_max_(output_max) {
  if (!std::isfinite(sample_time_s) || sample_time_s <= 0.0) {
    std::ostringstream os;
    os << "sample_time_s = " << sample_time_s << ": must be a finite number > 0";
    throw ParameterError(os.str());
  }
  if (!std::isfinite(output_min) || !std::isfinite(output_max) || !(output_min < output_max)) {
    std::ostringstream os;
    os << "output_min = " << output_min << ", output_max = " << output_max
       << ": must be finite with output_min < output_max";
    throw ParameterError(os.str());
  }
}

Command Controller::finish(double unsaturated) const {
  Command c;
  c.unsaturated = unsaturated;
  c.value = std::clamp(unsaturated, output_min_, output_max_);
  c.status = (c.value != unsaturated) ? StepStatus::saturated : StepStatus::ok;
  return c;
}

void Controller::set_estimate_names(std::vector<std::string> names) {
  estimate_names_ = std::move(names);
  estimates_.assign(estimate_names_.size(), 0.0);
}

}  // namespace maglev::control
