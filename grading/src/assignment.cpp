// Parsing and validation of assignment specs (docs/grading.md). The experiment parts (plant,
// reference, timing) are checked by the experiment parser itself, on the documents the grader
// will run (with an open-loop validation controller), and its problems are reported under the
// spec's paths.
#include "maglev/grading/assignment.h"

#include "maglev/config/issues.h"

#include "maglev/config/controller_schema.h"
#include "maglev/config/json_text.h"
#include "maglev/sim/simulated_rig.h"

#include <algorithm>
#include <set>

namespace maglev::grading {

using config::ConfigIssue;
using config::Issues;
using config::ObjectReader;
using config::index_path;
using config::join;

namespace {

// The controller the spec's experiment parts are validated with (open loop, zero command: it
// builds on every preset), so that plant, reference and timing are checked by the experiment
// parser itself before any submission exists. Never graded.
const json& validation_controller() {
  static const json c = {{"type", "open-loop"},
                         {"parameters", {{"profile", {{"type", "constant"}, {"value", 0.0}}}}}};
  return c;
}

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

// The step metrics are null unless the reference is piecewise constant.
bool is_step_metric(const std::string& m) {
  return m == "overshoot_pct" || m == "rise_time_s" || m == "settling_time_s";
}
const std::vector<std::string>& piecewise_constant_references() {
  static const std::vector<std::string> r{"constant", "steps", "square", "prbs"};
  return r;
}

}  // namespace

std::string to_string(Comparison c) {
  switch (c) {
    case Comparison::at_most: return "at_most";
    case Comparison::at_least: return "at_least";
    case Comparison::abs_at_most: return "abs_at_most";
  }
  return "at_most";
}

double Assignment::max_points() const {
  double s = 0.0;
  for (const auto& c : rubric) s += c.points;
  return s;
}

// The laws of the controller-parameter table (controller_schema.h) valid for `preset`; every
// law of any preset when the preset is not known (so the message still lists them).
std::vector<std::string> controller_types(const std::string& preset) {
  std::vector<std::string> out;
  const auto& names = control::preset_names();
  const bool known = std::find(names.begin(), names.end(), preset) != names.end();
  for (const auto& p : names) {
    if (known && p != preset) continue;
    const auto model = control::make_nominal_model(std::string(p));
    for (const auto& t : config::controller_types(*model))
      if (std::find(t.presets.begin(), t.presets.end(), model->preset()) != t.presets.end() &&
          std::find(out.begin(), out.end(), t.type) == out.end())
        out.push_back(t.type);
  }
  return out;
}

std::vector<std::string> metric_names() {
  std::vector<std::string> names;
  const json m = config::metrics_to_json(control::Metrics{});
  for (auto it = m.begin(); it != m.end(); ++it) names.push_back(it.key());
  return names;
}

namespace {

// What the parts of a spec are read with: the reader of the top level, the assignment being
// built, the expanded spec, and the nominal experiment the hidden plants vary.
struct SpecReader {
  const json& spec;
  ObjectReader& top;
  Assignment& a;
  json& out;
  Issues& issues;
  json nominal_plant = json::object();   // plant (without its preset)
  json nominal_doc = json::object();     // reference and timing, then the plant
  std::string reference_type;
  bool preset_ok = false;
  bool nominal_ok = false;
};

void read_allowed_types(SpecReader& S) {
  const auto types = controller_types(S.a.preset);
  if (const json* t = S.top.get("allowed_controller_types")) {
    if (!t->is_array() || t->empty()) {
      S.issues.add("allowed_controller_types", t, "must be a non-empty array of controller types (" + join(types) + ")");
    } else {
      for (size_t k = 0; k < t->size(); ++k) {
        const json& v = (*t)[k];
        auto& allowed = S.a.allowed_controller_types;
        if (!v.is_string() || std::find(types.begin(), types.end(), v.get<std::string>()) == types.end())
          S.issues.add(index_path("allowed_controller_types", k), &v, "must be one of " + join(types));
        else if (std::find(allowed.begin(), allowed.end(), v.get<std::string>()) != allowed.end())
          S.issues.add(index_path("allowed_controller_types", k), &v, "is listed twice");
        else
          allowed.push_back(v.get<std::string>());
      }
    }
  } else {
    S.issues.add("allowed_controller_types", nullptr,
                 "is required: a non-empty array of controller types (" + join(types) + ")");
  }
  S.out["allowed_controller_types"] = S.a.allowed_controller_types;
}

// The nominal experiment (plant without its preset, reference, timing), checked by the
// experiment parser itself with the validation controller.
void read_nominal(SpecReader& S) {
  if (const json* p = S.top.get("plant")) {
    ObjectReader pr(*p, "plant", S.issues);
    for (const char* key : {"parameters", "seed", "initial_state"})
      if (const json* v = pr.get(key)) S.nominal_plant[key] = *v;
    pr.finish();   // plant.preset is refused here: the preset is the spec's top-level "preset"
  }
  for (const char* key : {"reference", "duration_s", "sample_time_s", "metrics_window"})
    if (const json* v = S.top.get(key)) S.nominal_doc[key] = *v;
  const json& spec = S.spec;
  if (S.top.has("reference") && spec["reference"].is_object() && spec["reference"].contains("type") &&
      spec["reference"]["type"].is_string())
    S.reference_type = spec["reference"]["type"].get<std::string>();
  S.preset_ok = !S.a.preset.empty();
  if (!S.preset_ok) return;
  json plant = S.nominal_plant;
  plant["preset"] = S.a.preset;
  S.nominal_doc["plant"] = plant;
  json doc = S.nominal_doc;
  doc["controller"] = validation_controller();
  try {
    const auto ex = config::parse_experiment(doc, sim::parse_options());
    json expanded = ex.document;
    expanded.erase("controller");
    S.a.plant_documents.push_back(S.nominal_doc);
    S.nominal_ok = true;
    for (auto it = expanded.begin(); it != expanded.end(); ++it)
      if (it.key() != "name" && it.key() != "description") S.out[it.key()] = it.value();
    S.out["plant"].erase("preset");
  } catch (const config::ConfigError& e) {
    for (auto i : e.issues()) {
      if (i.path == "plant.preset") continue;
      S.issues.list().push_back(std::move(i));
    }
  }
  // The parser reports a missing reference/duration under these paths already; nothing more.
}

// hidden_plants[k]'s own fields, and its plant checked by the experiment parser: only this
// plant's problems are reported here (the nominal plant's are reported once, by read_nominal).
void read_hidden_plant(SpecReader& S, const json& entry, size_t k, std::set<std::string>& names, json& hidden_out) {
  const std::string path = index_path("hidden_plants", k);
  ObjectReader hr(entry, path, S.issues);
  if (!hr.ok()) return;
  HiddenPlant hp;
  hp.name = "hidden-" + std::to_string(k + 1);
  if (const json* n = hr.get("name")) {
    if (!n->is_string() || n->get<std::string>().empty()) S.issues.add(path + ".name", n, "must be a non-empty string");
    else hp.name = n->get<std::string>();
  }
  if (!names.insert(hp.name).second)
    S.issues.add(path + ".name", nullptr,
                 "\"" + hp.name + "\" names another plant already (names must be unique, and not \"nominal\")");
  const auto seed = hr.integer("seed", std::nullopt, 0, (1LL << 53));
  if (seed) hp.seed = static_cast<std::uint64_t>(*seed);
  bool shape_ok = seed.has_value();
  if (const json* v = hr.get("parameters")) {
    if (!v->is_object()) {
      S.issues.add(path + ".parameters", v, "must be a JSON object of parameter names to numbers");
      shape_ok = false;
    } else {
      hp.parameters = *v;
    }
  }
  if (const json* v = hr.get("variations")) {
    if (!v->is_object()) {
      S.issues.add(path + ".variations", v, "must be a JSON object of parameter names to relative spreads in [0, 0.5]");
      shape_ok = false;
    } else {
      hp.variations = *v;
    }
  }
  hr.finish();
  if (!shape_ok || !S.preset_ok) return;

  json plant = S.nominal_plant;
  plant["preset"] = S.a.preset;
  json params = plant.contains("parameters") && plant["parameters"].is_object() ? plant["parameters"] : json::object();
  for (auto it = hp.parameters.begin(); it != hp.parameters.end(); ++it) params[it.key()] = it.value();
  plant["parameters"] = params;
  plant["seed"] = hp.seed;
  plant["variations"] = hp.variations;
  json doc = S.nominal_doc;
  doc["plant"] = plant;
  json check = doc;
  check["controller"] = validation_controller();
  json hout = {{"name", hp.name}, {"seed", hp.seed}, {"parameters", hp.parameters}, {"variations", hp.variations}};
  try {
    const auto ex = config::parse_experiment(check, sim::parse_options());
    hp.varied = ex.plant.varied;
    if (S.nominal_ok) S.a.plant_documents.push_back(doc);
  } catch (const config::ConfigError& e) {
    for (auto i : e.issues()) {
      if (starts_with(i.path, "plant.variations") || i.path == "plant.seed") {
        i.path = path + i.path.substr(std::string("plant").size());
      } else if (starts_with(i.path, "plant.parameters.")) {
        const std::string key = i.path.substr(std::string("plant.parameters.").size());
        if (!hp.parameters.contains(key)) continue;
        i.path = path + ".parameters." + key;
      } else {
        continue;
      }
      S.issues.list().push_back(std::move(i));
    }
  }
  hidden_out.push_back(hout);
  S.a.hidden_plants.push_back(std::move(hp));
}

void read_hidden_plants(SpecReader& S) {
  json hidden_out = json::array();
  if (const json* h = S.top.get("hidden_plants")) {
    if (!h->is_array()) {
      S.issues.add("hidden_plants", h, "must be an array of hidden plants {\"seed\", \"variations\", \"parameters\"}");
    } else {
      std::set<std::string> names{"nominal"};
      for (size_t k = 0; k < h->size(); ++k) read_hidden_plant(S, (*h)[k], k, names, hidden_out);
    }
  }
  S.out["hidden_plants"] = hidden_out;
}

void read_rubric(SpecReader& S) {
  const std::vector<std::string> metrics = metric_names();
  const std::vector<std::string> comparisons{"at_most", "at_least", "abs_at_most"};
  json rubric_out = json::array();
  const json* r = S.top.get("rubric");
  if (!r) {
    S.issues.add("rubric", nullptr, "is required: a non-empty array of criteria {\"metric\", \"comparison\", \"bound\", \"points\"}");
  } else if (!r->is_array() || r->empty()) {
    S.issues.add("rubric", r, "must be a non-empty array of criteria {\"metric\", \"comparison\", \"bound\", \"points\"}");
  } else {
    for (size_t k = 0; k < r->size(); ++k) {
      const std::string path = index_path("rubric", k);
      ObjectReader cr((*r)[k], path, S.issues);
      if (!cr.ok()) continue;
      Criterion c;
      c.metric = cr.choice("metric", metrics, std::nullopt);
      const std::string cmp = cr.choice("comparison", comparisons, std::nullopt);
      c.comparison = cmp == "at_least" ? Comparison::at_least : cmp == "abs_at_most" ? Comparison::abs_at_most : Comparison::at_most;
      c.bound = cr.number("bound", std::nullopt, cmp == "abs_at_most" ? config::non_negative() : config::any());
      c.points = cr.number("points", std::nullopt, config::non_negative());
      cr.finish();
      if (is_step_metric(c.metric) && !S.reference_type.empty()) {
        const auto& pc = piecewise_constant_references();
        if (std::find(pc.begin(), pc.end(), S.reference_type) == pc.end())
          S.issues.add(path + ".metric", &(*r)[k]["metric"],
                       "is never defined with a " + S.reference_type + " reference (step metrics need a reference of type " +
                           join(pc) + ")");
      }
      rubric_out.push_back({{"metric", c.metric}, {"comparison", cmp}, {"bound", c.bound}, {"points", c.points}});
      S.a.rubric.push_back(c);
    }
  }
  S.out["rubric"] = rubric_out;
}

}  // namespace

Assignment parse_assignment(const json& spec) {
  Issues issues;
  auto refuse = [&] { throw GradingError(GradingError::Kind::assignment, issues.list()); };
  ObjectReader top(spec, "", issues);
  if (!top.ok()) refuse();
  Assignment a;
  json out = json::object();
  for (const char* key : {"name", "description"})
    if (const json* v = top.get(key)) {
      if (!v->is_string()) issues.add(key, v, "must be a string");
      else out[key] = *v;
    }
  if (out.contains("name")) a.name = out["name"].get<std::string>();
  std::vector<std::string> presets(control::preset_names().begin(), control::preset_names().end());
  a.preset = top.choice("preset", presets, std::nullopt);
  out["preset"] = a.preset;

  SpecReader S{spec, top, a, out, issues, json::object(), json::object(), std::string(), false, false};
  read_allowed_types(S);
  const auto mce = top.integer("max_contact_events", 0, 0, 1000000);
  a.max_contact_events = mce ? static_cast<long>(*mce) : 0;
  out["max_contact_events"] = a.max_contact_events;
  read_nominal(S);
  read_hidden_plants(S);
  read_rubric(S);
  top.finish();
  if (!issues.empty()) refuse();
  a.spec = out;
  return a;
}

}  // namespace maglev::grading
