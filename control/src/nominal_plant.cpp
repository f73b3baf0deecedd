// Fixed-step RK4 integration of a nominal model with hard travel stops (see plant.h).
#include "maglev/control/plant.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace maglev::control {

NominalPlant::NominalPlant(std::unique_ptr<NominalModel> model, Vector initial_state,
                           double sample_time_s, int substeps)
    : model_(std::move(model)), x0_(std::move(initial_state)), Ts_(sample_time_s), substeps_(substeps) {
  if (!model_) throw ParameterError("model: a nominal plant needs a model");
  const int n = model_->states();
  if (x0_.size() != n)
    throw ParameterError("initial_state: must have " + std::to_string(n) + " entries, got " +
                         std::to_string(x0_.size()));
  if (!x0_.allFinite()) throw ParameterError("initial_state: must hold finite numbers");
  const double g = x0_(model_->gap_index());
  if (g < model_->gap_min_m() || g > model_->gap_max_m()) {
    std::ostringstream os;
    os << "initial_state.gap_m = " << g << ": must be within the travel [" << model_->gap_min_m()
       << ", " << model_->gap_max_m() << "] m";
    throw ParameterError(os.str());
  }
  if (!std::isfinite(Ts_) || Ts_ <= 0.0) throw ParameterError("sample_time_s: must be > 0");
  if (substeps_ < 1) throw ParameterError("substeps: must be >= 1");
  x_ = x0_;
  k1_ = k2_ = k3_ = k4_ = tmp_ = Vector::Zero(n);
}

Measurement NominalPlant::measure() const {
  Measurement m;
  m.gap_m = x_(model_->gap_index());
  if (model_->current_index() >= 0) m.current_A = x_(model_->current_index());
  return m;
}

Measurement NominalPlant::start() {
  x_ = x0_;
  events_ = {};
  const double g = x_(model_->gap_index());
  at_stop_ = (g <= model_->gap_min_m() || g >= model_->gap_max_m());
  return measure();
}

void NominalPlant::enforce_travel() {
  const int gi = model_->gap_index(), vi = model_->velocity_index();
  const double lo = model_->gap_min_m(), hi = model_->gap_max_m();
  bool stop = false;
  if (x_(gi) <= lo) {
    x_(gi) = lo;
    if (x_(vi) < 0.0) x_(vi) = 0.0;
    stop = true;
  } else if (x_(gi) >= hi) {
    x_(gi) = hi;
    if (x_(vi) > 0.0) x_(vi) = 0.0;
    stop = true;
  }
  if (stop && !at_stop_) ++events_.contact_events;
  at_stop_ = stop;
}

Measurement NominalPlant::apply(double u) {
  const double h = Ts_ / substeps_;
  const NominalModel& m = *model_;
  for (int s = 0; s < substeps_; ++s) {
    m.rhs(x_.data(), u, k1_.data());
    tmp_ = x_ + 0.5 * h * k1_;
    m.rhs(tmp_.data(), u, k2_.data());
    tmp_ = x_ + 0.5 * h * k2_;
    m.rhs(tmp_.data(), u, k3_.data());
    tmp_ = x_ + h * k3_;
    m.rhs(tmp_.data(), u, k4_.data());
    x_ += (h / 6.0) * (k1_ + 2.0 * k2_ + 2.0 * k3_ + k4_);
    enforce_travel();
  }
  return measure();
}

}  // namespace maglev::control
