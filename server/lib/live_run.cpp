// LiveRun: an experiment with live changes, shared by real-time sessions and replays.
#include "maglev/server/live_run.h"

#include <cstring>

namespace maglev::server {

using nlohmann::json;

LiveRun::LiveRun(const json& document, const config::ParseOptions& options)
    : experiment_(config::parse_experiment(document, options)) {
  plant_ = sim::make_simulated_rig(experiment_);
  loop_ = std::make_unique<control::Loop>(*plant_, *experiment_.controller, *experiment_.reference,
                                          experiment_.duration_s);
  loop_->start();
  reference_json_ = experiment_.document.at("reference");
  controller_json_ = experiment_.document.at("controller");
}

LiveRun::LiveRun(const json& document, const config::ParseOptions& options,
                 const std::function<std::unique_ptr<control::Plant>(const config::Experiment&)>& make_plant)
    : experiment_(config::parse_experiment(document, options)) {
  plant_ = make_plant(experiment_);
  loop_ = std::make_unique<control::Loop>(*plant_, *experiment_.controller, *experiment_.reference,
                                          experiment_.duration_s);
  reference_json_ = experiment_.document.at("reference");
  controller_json_ = experiment_.document.at("controller");
}

json LiveRun::apply_change(const json& change) {
  if (!change.is_object() || change.size() != 1 || (!change.contains("reference") && !change.contains("controller")))
    throw config::ConfigError({{"", change.dump(),
                                "a change is {\"reference\": {...}} or {\"controller\": {\"parameters\": {...}}}"}});
  if (change.contains("reference")) {
    const json& patch = change["reference"];
    if (!patch.is_object())
      throw config::ConfigError({{"reference", patch.dump(), "must be a JSON object"}});
    json merged = reference_json_;
    if (patch.contains("type") && patch["type"] != merged.value("type", json()))
      merged = patch;
    else
      merged.merge_patch(patch);
    json expanded;
    auto ref = config::parse_reference(merged, experiment_.controller_model->operating_gap_m(), &expanded,
                                       "reference", "_m");
    const double Ts = loop_->sample_time_s();
    const auto& m = *experiment_.controller_model;
    if (auto why = config::reference_outside_travel(*ref, static_cast<double>(loop_->samples_done()) * Ts,
                                                    static_cast<double>(loop_->samples_total()) * Ts, Ts,
                                                    m.gap_min_m(), m.gap_max_m()))
      throw config::ConfigError({{"reference", patch.dump(), *why}});
    loop_->set_reference(*ref);
    reference_ = std::move(ref);
    reference_json_ = expanded;
    return {{"kind", "reference"}, {"reference", expanded}};
  }
  const json& patch = change["controller"];
  if (!patch.is_object())
    throw config::ConfigError({{"controller", patch.dump(), "must be a JSON object"}});
  for (auto it = patch.begin(); it != patch.end(); ++it)
    if (it.key() != "parameters" && !(it.key() == "type" && it.value() == controller_json_.value("type", json())))
      throw config::ConfigError({{"controller." + it.key(), it.value().dump(),
                                  "a live change may set only controller.parameters (the law stays " +
                                      controller_json_.value("type", std::string()) + ")"}});
  json merged = controller_json_;
  merged.erase("from_paper");
  if (patch.contains("parameters")) merged["parameters"].merge_patch(patch["parameters"]);
  json expanded;
  auto ctl = config::parse_controller(merged, *experiment_.controller_model, experiment_.sample_time_s,
                                      &expanded, "controller");
  try {
    loop_->set_controller(*ctl);
  } catch (const control::ParameterError& e) {
    throw config::ConfigError({{"controller", patch.dump(), e.what()}});
  }
  controller_ = std::move(ctl);
  controller_json_ = expanded;
  return {{"kind", "controller"}, {"controller", expanded}};
}

std::unique_ptr<LiveRun> replay_run(const json& document, const std::vector<RunChange>& changes, long samples) {
  config::ParseOptions options = sim::parse_options();
  options.max_duration_s = 1e9;   // a stored run is replayed whatever today's session limit
  auto run = std::make_unique<LiveRun>(document, options);
  size_t next = 0;
  auto& loop = run->loop();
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
