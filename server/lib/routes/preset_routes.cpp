// The presets (the three rigs' nominal models with their parameters, paper designs and
// controller tables) and the design preview: a controller's gains and poles before a run.
#include "lab.h"

#include "maglev/config/controller_schema.h"
#include "maglev/config/design.h"
#include "maglev/config/design_views.h"
#include "maglev/config/experiment.h"
#include "maglev/sim/simulated_rig.h"

#include <optional>

namespace maglev::server {
namespace {

json preset_json(const std::string& p) {
  auto model = control::make_nominal_model(p);
  json params = json::array();
  for (const auto& s : model->parameter_specs())
    params.push_back({{"name", s.name}, {"value", model->get(s.name)}, {"unit", s.unit}, {"min", s.min}, {"max", s.max},
                      {"description", s.description}});
  json extra = json::array();
  const auto sim_options = sim::parse_options();
  for (const auto& e : sim_options.extra_plant_parameters.at(p))
    extra.push_back({{"name", e.name}, {"min", e.min}, {"max", e.max}, {"description", e.description}});
  return {{"preset", p},
          {"operating_gap_m", model->operating_gap_m()},
          {"input", {{"min", model->input_min()}, {"max", model->input_max()}, {"unit", model->input_unit()}}},
          {"parameters", params},
          {"simulation_parameters", extra},
          {"designs", config::paper_designs(p)},
          // every controller type with its parameters' limits: the table parse_controller reads
          {"controllers", config::controller_schema(*model)}};
}

Answer presets(Lab& lab, Call& call) {
  call.need_user();
  json out = json::array();
  for (const std::string& p : control::preset_names()) out.push_back(preset_json(p));
  return reply(call, {{"presets", out}, {"min_sample_time_s", config::kMinSampleTime_s},
                      {"max_sample_time_s", config::kMaxSampleTime_s}, {"max_session_s", lab.options.max_session_s}});
}

// The controller is read as in an experiment document (the same paths in its errors), on the
// preset's nominal plant, for one sample.
Answer preview(Lab&, Call& call) {
  call.need_user();
  const json body = object_with(parse_body(call.req), {"plant", "controller", "sample_time_s"}, "body");
  json doc = {{"controller", body.value("controller", json())},
              {"reference", {{"type", "constant"}}},
              {"sample_time_s", body.value("sample_time_s", json(0.001))}};
  doc["duration_s"] = doc["sample_time_s"];
  doc["plant"] = body.contains("plant") && body["plant"].is_object() && body["plant"].contains("preset")
                     ? json{{"preset", body["plant"]["preset"]}}
                     : body.value("plant", json());
  const auto ex = config::parse_experiment(doc, sim::parse_options());
  return reply(call, {{"controller", ex.document["controller"]},
                      {"output_min", ex.controller->output_min()},
                      {"output_max", ex.controller->output_max()},
                      {"design", config::design_summary(ex)}});
}

// The design views of a whole experiment (config::design_views): Bode and margins, pole-zero
// maps, the predicted run, a root locus. The experiment is read as a run would read it (its
// errors have the document's paths); the options' errors have theirs (locus.parameter, ...).
Answer design(Lab& lab, Call& call) {
  call.need_user();
  const json body = object_with(parse_body(call.req), {"experiment", "locus", "bode_points"}, "body");
  if (!body.contains("experiment")) throw HttpError{http::status::bad_request, "body.experiment: missing: the experiment document to analyse"};
  const auto ex = config::parse_experiment(body["experiment"], sim::parse_options());
  // A dear request (a long prediction, a fine locus or Bode plot: up to about 0.2 s) takes one of
  // max_concurrent_designs slots, so that they never hold every handler thread; the page's
  // usual ones (a run of a minute, 81 locus values, 400 frequencies: milliseconds) need none.
  const auto asked = [&](const char* group, const char* key, long long fallback) {
    const json* g = group ? (body.contains(group) && body[group].is_object() ? &body[group] : nullptr) : &body;
    return g && g->contains(key) && (*g)[key].is_number() ? (*g)[key].get<double>() : static_cast<double>(fallback);
  };
  const bool dear = ex.duration_s / ex.sample_time_s > 2e5 || asked("locus", "points", 81) > 101 || asked(nullptr, "bode_points", 400) > 1000;
  std::optional<ComputeSlot> slot;
  if (dear) slot.emplace(lab.designs_running, lab.options.max_concurrent_designs, "long design view(s)", "max_concurrent_designs");
  json options = json::object();
  for (const char* k : {"locus", "bode_points"})
    if (body.contains(k)) options[k] = body[k];
  json out = config::design_views(ex, options);
  out["experiment"] = ex.document;
  return reply(call, out);
}

}  // namespace

std::vector<Route> preset_routes() {
  using v = http::verb;
  return {
      {v::get, "/api/presets", "presets with their parameters and paper designs", presets},
      {v::post, "/api/controllers/preview", "a controller's resulting gains and closed-loop poles, before running", preview},
      {v::post, "/api/design", "an experiment's design views: Bode plot and margins, pole-zero maps, predicted run, root locus", design},
  };
}

}  // namespace maglev::server
