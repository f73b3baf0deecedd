// The whole experiment document: top level, plant, controller model, and the metrics as JSON.
#include "maglev/config/issues.h"

#include "maglev/config/experiment.h"
#include "maglev/config/json_text.h"

#include <random>

namespace maglev::config {

namespace ctl = maglev::control;

namespace {

// Applies {name: number} overrides to a model, reporting bad names and values under `path`.
void apply_overrides(const json& overrides, const std::string& path, ctl::NominalModel& model,
                     const std::vector<ExtraParameter>* extra, json* kept, Issues& issues) {
  if (!overrides.is_object()) {
    issues.add(path, &overrides, "must be a JSON object of parameter names to numbers");
    return;
  }
  for (auto it = overrides.begin(); it != overrides.end(); ++it) {
    const std::string p = path + "." + it.key();
    const ctl::ParameterSpec* spec = nullptr;
    for (const auto& s : model.parameter_specs())
      if (s.name == it.key()) spec = &s;
    const ExtraParameter* ex = nullptr;
    if (!spec && extra)
      for (const auto& e : *extra)
        if (e.name == it.key()) ex = &e;
    if (!spec && !ex) {
      std::vector<std::string> names;
      for (const auto& s : model.parameter_specs()) names.push_back(s.name);
      if (extra) for (const auto& e : *extra) names.push_back(e.name);
      issues.add(p, &it.value(), "unknown parameter of preset " + model.preset() + " (accepted: " + join(names) + ")");
      continue;
    }
    const Range range = spec ? between(spec->min, spec->max) : between(ex->min, ex->max);
    const double v = ObjectReader::check_number(it.value(), p, range, issues);
    if (std::isnan(v)) continue;
    if (spec) {
      try {
        model.set(it.key(), v);
      } catch (const ctl::ParameterError& e) {
        issues.add(p, &it.value(), e.what());
      }
    }
    if (kept) (*kept)[it.key()] = v;
  }
}
// plant.variations: each parameter drawn within its relative spread from the plant's seed.
void apply_variations(const json& var, Experiment& ex, json& pout, Issues& issues) {
  if (!var.is_object()) {
    issues.add("plant.variations", &var, "must be a JSON object of parameter names to relative spreads in [0, 0.5]");
    return;
  }
  // A stream of its own, so that variations do not change the noise sequence.
  std::mt19937_64 rng(ex.plant.seed ^ 0x9E3779B97F4A7C15ULL);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  for (auto it = var.begin(); it != var.end(); ++it) {
    const std::string vp = "plant.variations." + it.key();
    bool known = false;
    for (const auto& sp : ex.plant.model->parameter_specs()) known |= sp.name == it.key();
    if (!known) {
      issues.add(vp, &it.value(), "unknown parameter of preset " + ex.plant.preset);
      continue;
    }
    const double spread = ObjectReader::check_number(it.value(), vp, between(0.0, 0.5), issues);
    if (std::isnan(spread)) continue;
    const double value = ex.plant.model->get(it.key()) * (1.0 + spread * unit(rng));
    try {
      ex.plant.model->set(it.key(), value);
      ex.plant.varied[it.key()] = value;
      ex.plant.variations[it.key()] = spread;
    } catch (const ctl::ParameterError& e) {
      issues.add(vp, &it.value(), std::string("the varied value leaves the parameter's range: ") + e.what());
    }
  }
  pout["variations"] = ex.plant.variations;
}

// Initial state: at rest on the resting stop with no current unless given; a gap given off the
// stop gets the equilibrium current there unless the current is given too.
void read_initial_state(ObjectReader& p, Experiment& ex, json& pout, Issues& issues) {
  const ctl::NominalModel& m = *ex.plant.model;
  const bool rests_high = m.preset() == "ecp-730";   // the magnet rests on the coil (y = 0)
  const double rest_gap = rests_high ? m.gap_min_m() : m.gap_max_m();
  ex.plant.initial_state = ctl::Vector::Zero(m.states());
  ex.plant.initial_state(m.gap_index()) = rest_gap;
  if (const json* init = p.get("initial_state")) {
    ObjectReader ir(*init, "plant.initial_state", issues);
    const double gap = ir.number("gap_m", rest_gap, between(m.gap_min_m(), m.gap_max_m()));
    if (!std::isnan(gap)) ex.plant.initial_state(m.gap_index()) = gap;
    ex.plant.initial_state(m.velocity_index()) = ir.number("velocity_m_per_s", 0.0);
    if (m.current_index() >= 0) {
      double i0 = 0.0;
      if (!std::isnan(gap) && gap != rest_gap) {
        ctl::Vector x(m.states());
        double u = 0.0;
        if (m.equilibrium_at(gap, x.data(), u)) i0 = x(m.current_index());
      }
      ex.plant.initial_state(m.current_index()) = ir.number("coil_current_A", i0, non_negative());
    }
    ir.finish();
  }
  json iout = json::object();
  for (int k = 0; k < m.states(); ++k) iout[m.state_names()[static_cast<size_t>(k)]] = ex.plant.initial_state(k);
  pout["initial_state"] = iout;
}

// The plant part: the preset, its parameters (and the simulation's extra ones), the seed, the
// variations and the initial state. Returns the preset's nominal model (null without a preset).
std::unique_ptr<ctl::NominalModel> read_plant(const json& plant, const ParseOptions& options, Experiment& ex, json& out,
                                              Issues& issues) {
  ObjectReader p(plant, "plant", issues);
  std::vector<std::string> presets(ctl::preset_names().begin(), ctl::preset_names().end());
  ex.plant.preset = p.choice("preset", presets, std::nullopt);
  json pout = {{"preset", ex.plant.preset}};
  std::unique_ptr<ctl::NominalModel> nominal;
  if (!ex.plant.preset.empty()) {
    nominal = ctl::make_nominal_model(ex.plant.preset);
    ex.plant.model = nominal->clone();
    const auto extra_it = options.extra_plant_parameters.find(ex.plant.preset);
    const std::vector<ExtraParameter>* extra = extra_it == options.extra_plant_parameters.end() ? nullptr : &extra_it->second;
    json kept = json::object();
    if (const json* params = p.get("parameters")) apply_overrides(*params, "plant.parameters", *ex.plant.model, extra, &kept, issues);
    ex.plant.parameters = kept;
    pout["parameters"] = kept;
    const auto seed = p.integer("seed", 0, 0, (1LL << 53));
    ex.plant.seed = seed ? static_cast<std::uint64_t>(*seed) : 0;
    pout["seed"] = ex.plant.seed;
    if (const json* var = p.get("variations")) apply_variations(*var, ex, pout, issues);
    read_initial_state(p, ex, pout, issues);
  }
  p.finish();
  out["plant"] = pout;
  return nominal;
}

// sample_time_s, duration_s, the metrics window, name and description.
void read_timing(ObjectReader& top, const json& document, const ParseOptions& options, const ctl::NominalModel* nominal,
                 Experiment& ex, json& out, Issues& issues) {
  const double default_Ts = nominal ? nominal->default_sample_time_s() : 1e-3;
  ex.sample_time_s = top.number("sample_time_s", default_Ts, between(kMinSampleTime_s, kMaxSampleTime_s));
  ex.duration_s = top.number("duration_s", std::nullopt, {0.0, options.max_duration_s, true, false});
  out["sample_time_s"] = ex.sample_time_s;
  out["duration_s"] = ex.duration_s;
  if (!std::isnan(ex.sample_time_s) && !std::isnan(ex.duration_s) && ex.duration_s < ex.sample_time_s)
    issues.add("duration_s", &document["duration_s"], "must be at least one sample time (" + num_text(ex.sample_time_s) + " s)");
  if (const json* w = top.get("metrics_window")) {
    ObjectReader wr(*w, "metrics_window", issues);
    ex.metrics_options.window_start_s = wr.number("start_s", 0.0, non_negative());
    const json* end = wr.get("end_s");
    json wout = {{"start_s", ex.metrics_options.window_start_s}};
    if (end) {
      ex.metrics_options.window_end_s = ObjectReader::check_number(*end, "metrics_window.end_s", positive(), issues);
      wout["end_s"] = ex.metrics_options.window_end_s;
    }
    wr.finish();
    out["metrics_window"] = wout;
  }
  for (const char* key : {"name", "description"})
    if (const json* v = top.get(key)) {
      if (!v->is_string()) issues.add(key, v, "must be a string");
      else out[key] = *v;
    }
}

// The controller (on the controller's model) and the reference, parsed even when other parts
// failed, so that one answer lists every problem.
void read_controller_and_reference(const json* controller, const json* reference, const ctl::NominalModel* nominal,
                                   Experiment& ex, json& out, Issues& issues) {
  if (controller && ex.controller_model && !std::isnan(ex.sample_time_s)) {
    try {
      json e;
      ex.controller = parse_controller(*controller, *ex.controller_model, ex.sample_time_s, &e, "controller");
      out["controller"] = e;
    } catch (const ConfigError& e) {
      for (const auto& i : e.issues()) issues.list().push_back(i);
    }
  } else if (controller && !controller->is_object()) {
    issues.add("controller", controller, "must be a JSON object");
  }
  if (!reference) return;
  try {
    json e;
    ex.reference = parse_reference(*reference, nominal ? nominal->operating_gap_m() : 0.0, &e, "reference", "_m");
    out["reference"] = e;
    if (nominal && !std::isnan(ex.sample_time_s) && !std::isnan(ex.duration_s))
      if (auto why = reference_outside_travel(*ex.reference, 0.0, ex.duration_s, ex.sample_time_s, nominal->gap_min_m(),
                                              nominal->gap_max_m()))
        issues.add("reference", reference, *why);
  } catch (const ConfigError& e) {
    for (const auto& i : e.issues()) issues.list().push_back(i);
  }
}

}  // namespace

Experiment parse_experiment(const json& document, const ParseOptions& options) {
  Issues issues;
  ObjectReader top(document, "", issues);
  if (!top.ok()) issues.throw_if_any();
  Experiment ex;
  json out = json::object();
  const json* plant = top.get("plant");
  std::unique_ptr<ctl::NominalModel> nominal;
  if (!plant) issues.add("plant", nullptr, "is required: {\"preset\": ...}");
  else nominal = read_plant(*plant, options, ex, out, issues);
  read_timing(top, document, options, nominal.get(), ex, out, issues);
  // The controller is designed on its own model: the preset's nominal one, or controller.model.
  const json* controller = top.get("controller");
  if (!controller) issues.add("controller", nullptr, "is required: {\"type\": ..., \"parameters\": {...}}");
  if (nominal && controller && controller->is_object()) {
    ex.controller_model = nominal->clone();
    if (controller->contains("model"))
      apply_overrides((*controller)["model"], "controller.model", *ex.controller_model, nullptr, nullptr, issues);
  }
  const json* reference = top.get("reference");
  if (!reference) issues.add("reference", nullptr, "is required: {\"type\": ..., ...}");
  top.finish();
  read_controller_and_reference(controller, reference, nominal.get(), ex, out, issues);
  issues.throw_if_any();
  ex.document = out;
  return ex;
}

std::optional<std::string> reference_outside_travel(const ctl::Reference& reference, double from_s, double to_s,
                                                    double sample_time_s, double gap_min_m, double gap_max_m) {
  const auto first = static_cast<long>(std::ceil(from_s / sample_time_s - 1e-9));
  const auto end = static_cast<long>(std::lround(to_s / sample_time_s));
  for (long k = std::max(0L, first); k < end; ++k) {
    const double t = static_cast<double>(k) * sample_time_s;
    const double r = reference.value(t);
    if (!(r >= gap_min_m && r <= gap_max_m))
      return "reaches " + num_text(r) + " m at t = " + num_text(t) + " s, outside the travel [" + num_text(gap_min_m) +
             ", " + num_text(gap_max_m) + "] m of the preset";
  }
  return std::nullopt;
}

json metrics_to_json(const ctl::Metrics& m) {
  auto n = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  json j = {{"mae_m", n(m.mae_m)},
            {"rmse_m", n(m.rmse_m)},
            {"error_std_m", n(m.error_std_m)},
            {"command_rms", n(m.command_rms)},
            {"iae", n(m.iae)},
            {"ise", n(m.ise)},
            {"overshoot_pct", n(m.overshoot_pct)},
            {"rise_time_s", n(m.rise_time_s)},
            {"settling_time_s", n(m.settling_time_s)},
            {"steady_state_error_m", n(m.steady_state_error_m)},
            {"saturation_fraction", n(m.saturation_fraction)},
            {"contact_events", m.contact_events},
            {"slip_events", m.slip_events}};
  j["current_estimate_mae_A"] = m.current_estimate_mae_A ? n(*m.current_estimate_mae_A) : json(nullptr);
  return j;
}

}  // namespace maglev::config
