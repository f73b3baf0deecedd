// LiveRun: an experiment with live changes, shared by real-time sessions and replays.
#include "maglev/server/live_run.h"

#include <algorithm>
#include <cmath>
#include <cstring>

namespace maglev::server {

using nlohmann::json;

LiveRun::LiveRun(config::Experiment experiment, std::unique_ptr<control::Plant> plant)
    : experiment_(std::move(experiment)), plant_(std::move(plant)) {
  loop_ = std::make_unique<control::Loop>(*plant_, *experiment_.controller, *experiment_.reference,
                                          experiment_.duration_s);
  reference_json_ = accepted_reference_ = experiment_.document.at("reference");
  controller_json_ = accepted_controller_ = experiment_.document.at("controller");
}

std::unique_ptr<LiveRun> LiveRun::on_twin(const json& document, const config::ParseOptions& options) {
  config::Experiment ex = config::parse_experiment(document, options);
  auto plant = sim::make_simulated_rig(ex);
  return std::make_unique<LiveRun>(std::move(ex), std::move(plant));
}

json LiveRun::apply_change(const json& change) {
  PreparedChange p = prepare_change(change, loop_->samples_done());
  json recorded = p.recorded;
  install_change(std::move(p));
  return recorded;
}

PreparedChange LiveRun::prepare_change(const json& change, long at_sample) {
  if (!change.is_object() || change.size() != 1 || (!change.contains("reference") && !change.contains("controller")))
    throw config::ConfigError({{"", config::short_dump(change),
                                "a change is {\"reference\": {...}} or {\"controller\": {\"parameters\": {...}}}"}});
  PreparedChange out;
  if (change.contains("reference")) {
    const json& patch = change["reference"];
    if (!patch.is_object())
      throw config::ConfigError({{"reference", config::short_dump(patch), "must be a JSON object"}});
    json merged = accepted_reference_;
    if (patch.contains("type") && patch["type"] != merged.value("type", json()))
      merged = patch;
    else
      merged.merge_patch(patch);
    json expanded;
    auto ref = config::parse_reference(merged, experiment_.controller_model->operating_gap_m(), &expanded,
                                       "reference", "_m");
    const double Ts = loop_->sample_time_s();
    const auto& m = *experiment_.controller_model;
    if (auto why = config::reference_outside_travel(*ref, static_cast<double>(at_sample) * Ts,
                                                    static_cast<double>(loop_->samples_total()) * Ts, Ts,
                                                    m.gap_min_m(), m.gap_max_m()))
      throw config::ConfigError({{"reference", config::short_dump(patch), *why}});
    accepted_reference_ = expanded;
    out.recorded = {{"kind", "reference"}, {"reference", expanded}};
    out.reference = std::move(ref);
    return out;
  }
  const json& patch = change["controller"];
  if (!patch.is_object())
    throw config::ConfigError({{"controller", config::short_dump(patch), "must be a JSON object"}});
  for (auto it = patch.begin(); it != patch.end(); ++it)
    if (it.key() != "parameters" && !(it.key() == "type" && it.value() == accepted_controller_.value("type", json())))
      throw config::ConfigError({{"controller." + it.key(), config::short_dump(it.value()),
                                  "a live change may set only controller.parameters (the law stays " +
                                      accepted_controller_.value("type", std::string()) + ")"}});
  json merged = accepted_controller_;
  merged.erase("from_paper");
  if (patch.contains("parameters")) merged["parameters"].merge_patch(patch["parameters"]);
  json expanded;
  auto ctl = config::parse_controller(merged, *experiment_.controller_model, experiment_.sample_time_s,
                                      &expanded, "controller");
  // The checks of Loop::set_controller, made here so that an installed change cannot fail.
  const auto a = ctl->estimate_names();
  const auto b = loop_->controller().estimate_names();
  if (std::abs(ctl->sample_time_s() - loop_->sample_time_s()) > 1e-12 * loop_->sample_time_s())
    throw config::ConfigError({{"controller", config::short_dump(patch), "the new controller's sample time differs from the loop's"}});
  if (!std::equal(a.begin(), a.end(), b.begin(), b.end()))
    throw config::ConfigError({{"controller", config::short_dump(patch), "the new controller records other estimates (a different law)"}});
  accepted_controller_ = expanded;
  out.recorded = {{"kind", "controller"}, {"controller", expanded}};
  out.controller = std::move(ctl);
  return out;
}

void LiveRun::install_change(PreparedChange&& change) {
  if (change.reference) {
    loop_->set_reference(*change.reference);
    reference_ = std::move(change.reference);
    reference_json_ = change.recorded.at("reference");
  }
  if (change.controller) {
    loop_->set_controller(*change.controller);   // checked by prepare_change: does not throw
    controller_ = std::move(change.controller);
    controller_json_ = change.recorded.at("controller");
  }
}

void LiveRun::note_applied(const json& recorded) {
  const std::string kind = recorded.value("kind", "");
  if (kind == "reference" && recorded.contains("reference")) reference_json_ = recorded["reference"];
  if (kind == "controller" && recorded.contains("controller")) controller_json_ = recorded["controller"];
}

std::unique_ptr<LiveRun> replay_run(const json& document, const std::vector<RunChange>& changes, long samples) {
  config::ParseOptions options = sim::parse_options();
  options.max_duration_s = 1e9;   // a stored run is replayed whatever today's session limit
  auto run = LiveRun::on_twin(document, options);
  size_t next = 0;
  auto& loop = run->loop();
  loop.start();   // as a session starts it: before any change of sample 0
  while (loop.samples_done() < samples) {
    while (next < changes.size() && changes[next].sample <= loop.samples_done()) {
      const json& c = changes[next].change;
      if (c.value("kind", "") == "reference") run->apply_change({{"reference", c.at("reference")}});
      else run->apply_change({{"controller", c.at("controller")}});
      ++next;
    }
    if (!loop.step()) break;
  }
  return run;
}

TraceChunk trace_chunk(const control::Trace& trace, long first, long count) {
  TraceChunk chunk;
  chunk.first_sample = first;
  chunk.sample_count = count;
  const size_t cols = trace.columns();
  chunk.data.resize(static_cast<size_t>(count) * cols * sizeof(double));
  unsigned char* out = chunk.data.data();
  std::vector<std::span<const double>> columns;
  for (size_t c = 0; c < cols; ++c) columns.push_back(trace.column(c));
  for (long r = first; r < first + count; ++r)
    for (size_t c = 0; c < cols; ++c) {
      const double v = columns[c][static_cast<size_t>(r)];
      std::memcpy(out, &v, sizeof v);   // x86-64 and the Arduino's AVR are little-endian
      out += sizeof v;
    }
  return chunk;
}

}  // namespace maglev::server
