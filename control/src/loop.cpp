// The Loop (see loop.h); its Trace is in trace.cpp.
#include "maglev/control/loop.h"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace maglev::control {

Loop::Loop(Plant& plant, Controller& controller, const Reference& reference, double duration_s)
    : plant_(plant), controller_(&controller), reference_(&reference), Ts_(controller.sample_time_s()) {
  const double Tp = plant.sample_time_s();
  if (std::abs(Tp - Ts_) > 1e-12 * Ts_) {
    std::ostringstream os;
    os << "sample_time_s: the controller's " << Ts_ << " s differs from the plant's " << Tp << " s";
    throw ParameterError(os.str());
  }
  if (!std::isfinite(duration_s) || duration_s <= 0.0) {
    std::ostringstream os;
    os << "duration_s = " << duration_s << ": must be a finite number > 0";
    throw ParameterError(os.str());
  }
  samples_ = std::lround(duration_s / Ts_);
  if (samples_ < 1) throw ParameterError("duration_s: shorter than one sample");

  std::vector<std::string> states;
  const auto names = plant.state_names();
  for (int k = 0; k < static_cast<int>(names.size()); ++k) {
    if (k == plant.gap_index()) continue;
    state_cols_.push_back(k);
    states.push_back(names[static_cast<size_t>(k)]);
  }
  const auto est = controller.estimate_names();
  trace_ = Trace(std::move(states), std::vector<std::string>(est.begin(), est.end()));
  row_.assign(trace_.columns(), 0.0);
}

void Loop::reserve() {
  if (reserved_) return;
  trace_.reserve(static_cast<size_t>(samples_));
  reserved_ = true;
}

void Loop::start() {
  reserve();
  controller_->reset();
  meas_ = plant_.start();
  k_ = 0;
  started_ = true;
}

bool Loop::step() {
  if (!started_) start();
  if (k_ >= samples_) return false;
  const double t = static_cast<double>(k_) * Ts_;
  const double r = reference_->value(t);
  const auto x = plant_.true_state();
  const Command c = controller_->step(meas_, r);
  bool plant_limited = false;
  const double u = plant_.limit_command(c.value, &plant_limited);

  size_t j = 0;
  row_[j++] = t;
  row_[j++] = r;
  row_[j++] = (!x.empty() && plant_.gap_index() >= 0) ? x[static_cast<size_t>(plant_.gap_index())] : meas_.gap_m;
  row_[j++] = meas_.gap_m;
  row_[j++] = u;
  row_[j++] = (c.saturated() || plant_limited) ? 1.0 : 0.0;
  for (int s : state_cols_) row_[j++] = x.empty() ? kNaN : x[static_cast<size_t>(s)];
  for (double e : controller_->estimates()) row_[j++] = e;
  trace_.append(row_);

  meas_ = plant_.apply(u);
  ++k_;
  return true;
}

bool Loop::record(std::span<const double> row) {
  if (row.size() != trace_.columns())
    throw ParameterError("a recorded sample has " + std::to_string(row.size()) + " values; the trace has " +
                         std::to_string(trace_.columns()) + " columns");
  if (k_ >= samples_) return false;
  reserve();
  started_ = true;
  trace_.append(row);
  ++k_;
  return true;
}

void Loop::run() {
  start();
  while (step()) {
  }
}

Metrics Loop::metrics(const MetricsOptions& options) const {
  Metrics m = compute_metrics(trace_.metric_columns(), options);
  const PlantEvents ev = plant_.events();
  m.contact_events = ev.contact_events;
  m.slip_events = ev.slip_events;
  return m;
}

}  // namespace maglev::control

namespace maglev::control {

void Loop::set_controller(Controller& controller) {
  if (std::abs(controller.sample_time_s() - Ts_) > 1e-12 * Ts_)
    throw ParameterError("controller: the new controller's sample time differs from the loop's");
  const auto a = controller.estimate_names();
  const auto b = controller_->estimate_names();
  if (!std::equal(a.begin(), a.end(), b.begin(), b.end()))
    throw ParameterError("controller: the new controller records other estimates (a different law)");
  controller_ = &controller;
}

}  // namespace maglev::control
