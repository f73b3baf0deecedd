// `maglev-lab simulate DOC.json [--trace FILE.csv]` and `maglev-lab presets`.
#include "commands.h"
#include "maglev/control/version.h"

#include "maglev/config/experiment.h"
#include "maglev/control/loop.h"
#include "maglev/sim/batch.h"
#include "maglev/sim/simulated_rig.h"

#include <cstdlib>
#include <fstream>
#include <iostream>

namespace maglev::cli {

using nlohmann::json;

int simulate(int argc, char** argv) {
  std::string doc_path, trace_path;
  config::ParseOptions options = sim::parse_options();
  for (int k = 2; k < argc; ++k) {
    const std::string a = argv[k];
    if (a == "--trace" && k + 1 < argc) {
      trace_path = argv[++k];
    } else if (a == "--max-duration" && k + 1 < argc) {
      char* end = nullptr;
      options.max_duration_s = std::strtod(argv[++k], &end);
      if (!end || *end || !(options.max_duration_s > 0)) {
        std::cerr << "maglev-lab: --max-duration needs a number of seconds > 0\n";
        return 2;
      }
    } else if (doc_path.empty() && (a == "-" || a.rfind("--", 0) != 0)) {
      doc_path = a;
    } else {
      std::cerr << "usage: maglev-lab simulate DOC.json [--trace FILE.csv] [--max-duration S]\n";
      return 2;
    }
  }
  if (doc_path.empty()) {
    std::cerr << "usage: maglev-lab simulate DOC.json [--trace FILE.csv] [--max-duration S]\n";
    return 2;
  }
  json doc;
  if (!read_json(doc_path, doc)) return 2;
  try {
    const sim::BatchRun run = sim::run_batch(doc, options);
    const control::Metrics& m = run.metrics;
    const control::Loop& loop = *run.loop;
    json out = {{"software_version", maglev::software_version()},
                {"document", run.experiment.document},
                {"samples", loop.samples_done()},
                {"metrics", config::metrics_to_json(m)},
                {"events", {{"contact_events", m.contact_events}, {"slip_events", m.slip_events}}}};
    if (!trace_path.empty()) {
      std::ofstream f(trace_path);
      if (!f) {
        std::cerr << "maglev-lab: cannot write '" << trace_path << "'\n";
        return 2;
      }
      loop.trace().write_csv(f);
      if (!f) {
        std::cerr << "maglev-lab: writing '" << trace_path << "' failed\n";
        return 2;
      }
      out["trace"] = trace_path;
    }
    std::cout << out.dump(2) << "\n";
    return 0;
  } catch (const config::ConfigError& e) {
    std::cerr << e.to_json().dump(2) << "\n";
    return 1;
  } catch (const std::runtime_error& e) {   // the simulation itself failed (a fault, not bad input)
    std::cerr << json{{"error", e.what()}}.dump(2) << "\n";
    return 3;
  }
}

int presets(int, char**) {
  json all = json::array();
  for (const auto& name : control::preset_names()) {
    auto model = control::make_nominal_model(name);
    json params = json::array();
    for (const auto& s : model->parameter_specs())
      params.push_back({{"name", s.name}, {"unit", s.unit}, {"min", s.min}, {"max", s.max},
                        {"default", model->get(s.name)}, {"description", s.description}});
    const sim::NonIdealities ni = sim::default_nonidealities(name);
    const json ni_defaults = {{"noise_std_m", ni.noise_std_m},
                              {"quantization_m", ni.quantization_m},
                              {"current_noise_std_A", ni.current_noise_std_A},
                              {"restitution", ni.restitution},
                              {"static_friction_ratio", ni.static_friction_ratio},
                              {"coulomb_friction_ratio", ni.coulomb_friction_ratio},
                              {"stick_velocity_m_s", ni.stick_velocity_m_s}};
    json sim_params = json::array();
    for (const auto& e : sim::nonideality_parameters(name))
      sim_params.push_back({{"name", e.name}, {"min", e.min}, {"max", e.max},
                            {"default", ni_defaults.value(e.name, 0.0)}, {"description", e.description}});
    json states = json::array();
    for (const auto& s : model->state_names()) states.push_back(s);
    all.push_back({{"preset", name},
                   {"states", states},
                   {"input", {{"unit", model->input_unit()}, {"min", model->input_min()}, {"max", model->input_max()}}},
                   {"travel_m", {model->gap_min_m(), model->gap_max_m()}},
                   {"sample_time_s", model->default_sample_time_s()},
                   {"operating_gap_m", model->operating_gap_m()},
                   {"parameters", params},
                   {"simulation_parameters", sim_params},
                   {"paper_designs", config::paper_designs(name)}});
  }
  std::cout << json{{"presets", all}}.dump(2) << "\n";
  return 0;
}

}  // namespace maglev::cli
