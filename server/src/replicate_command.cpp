// `maglev-lab replicate`: runs the papers' experiments (examples/) on the simulated rig and puts
// the simulation's figures beside the papers' own (docs/replication.md).
#include "commands.h"

#include "maglev/sim/batch.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#ifndef MAGLEV_SOURCE_DIR
#define MAGLEV_SOURCE_DIR "."
#endif

namespace maglev::cli {

using nlohmann::json;

namespace {

struct Row {
  std::string paper, experiment, example, metric, unit;
  double scale;             // SI value × scale = value in `unit`
  std::string paper_value;  // as printed in the paper ("" when it prints none)
  std::string note;
  std::string window_start; // metrics window start, s ("" = the whole run)
  std::string design = "";  // the paper design run instead of the example's (from_paper), "" none
};

double metric_value(const sim::BatchRun& r, const std::string& name) {
  const json m = config::metrics_to_json(r.metrics);
  if (!m.contains(name) || m[name].is_null()) return NAN;
  return m[name].get<double>();
}

}  // namespace

int replicate(int argc, char** argv) {
  std::string dir = std::string(MAGLEV_SOURCE_DIR) + "/examples";
  bool markdown = false;
  for (int k = 2; k < argc; ++k) {
    const std::string a = argv[k];
    if (a == "--examples" && k + 1 < argc) dir = argv[++k];
    else if (a == "--markdown") markdown = true;
    else {
      std::cerr << "usage: maglev-lab replicate [--examples DIR] [--markdown]\n";
      return 2;
    }
  }
  const std::vector<Row> rows = {
      {"000", "PD Table 4, r = 5 mm, steady state", "cauca_pd_table4.json", "error_std_m", "m", 1, "0.000351",
       "paper: mean of 10 rig runs, N = 3900 samples, unit not printed", "1"},
      {"000", "PD Table 4, r = 5 mm, steady state", "cauca_pd_table4.json", "command_rms", "1", 1, "0.09251",
       "the normalized command must average about 0.295 to hold the ball, so the paper's 0.0925 cannot be the RMS of u itself", "1"},
      {"000", "PD Table 3, r = 5 mm", "cauca_pd_table3.json", "contact_events", "", 1, "",
       "the paper: the ball does not levitate", ""},
      {"001", "FL alone, r = 2 cm", "ecp_fl.json", "steady_state_error_m", "mm", 1e3, "",
       "the paper reports a large steady-state error (Fig. 7); PLANTS.md: about 2 mm", ""},
      {"001", "FL + PI, r = 2 cm", "ecp_fl_pi.json", "slip_events", "", 1, "",
       "the paper: stick-slip hunting (Fig. 10-12)", ""},
      {"001", "switched, r = 2 cm", "ecp_fl_switched.json", "steady_state_error_m", "mm", 1e3, "< 0.120",
       "Fig. 15: below 120 um", ""},
      {"001", "switched, r = 2 cm", "ecp_fl_switched.json", "slip_events", "", 1, "", "no slips once settled", ""},
      {"002", "CORi, steps", "quanser_cori_steps.json", "mae_m", "mm", 1e3, "0.2370", "Table III (rig)", ""},
      {"002", "CORi, steps", "quanser_cori_steps.json", "rmse_m", "mm", 1e3, "0.3489", "Table III (rig)", ""},
      {"002", "CORi, steps", "quanser_cori_steps.json", "current_estimate_mae_A", "A", 1, "0.0832", "Table III (rig)", ""},
      {"002", "CORi, steps, Km +10 %", "quanser_cori_steps_km110.json", "mae_m", "mm", 1e3, "", "", ""},
      {"002", "CORi, steps, Km +10 %", "quanser_cori_steps_km110.json", "rmse_m", "mm", 1e3, "", "", ""},
      {"002", "CORi, sine", "quanser_cori_sine.json", "mae_m", "mm", 1e3, "0.3245", "Table III (rig)", ""},
      {"002", "CORi, sine", "quanser_cori_sine.json", "rmse_m", "mm", 1e3, "0.3639", "Table III (rig)", ""},
      {"002", "CORi, sine", "quanser_cori_sine.json", "current_estimate_mae_A", "A", 1, "0.0536", "Table III (rig)", ""},
      {"002", "CORi, sine, Km +10 %", "quanser_cori_sine_km110.json", "mae_m", "mm", 1e3, "", "", ""},
      {"002", "CORi, sine, Km +10 %", "quanser_cori_sine_km110.json", "rmse_m", "mm", 1e3, "", "", ""},
      {"002", "CREM, steps", "quanser_crem_steps.json", "mae_m", "mm", 1e3, "1.1722", "Table III (rig)", ""},
      {"002", "CREM, steps", "quanser_crem_steps.json", "rmse_m", "mm", 1e3, "1.6032", "Table III (rig)", ""},
      {"002", "CREM, steps, Km +10 %", "quanser_crem_steps_km110.json", "mae_m", "mm", 1e3, "", "", ""},
      {"002", "CREM, steps, Km +10 %", "quanser_crem_steps_km110.json", "rmse_m", "mm", 1e3, "", "", ""},
      {"002", "CREM, sine", "quanser_crem_sine.json", "mae_m", "mm", 1e3, "1.4065", "Table III (rig)", ""},
      {"002", "CREM, sine", "quanser_crem_sine.json", "rmse_m", "mm", 1e3, "1.5104", "Table III (rig)", ""},
      {"002", "CREM, sine, Km +10 %", "quanser_crem_sine_km110.json", "mae_m", "mm", 1e3, "", "", ""},
      {"002", "CREM, sine, Km +10 %", "quanser_crem_sine_km110.json", "rmse_m", "mm", 1e3, "", "", ""},
      // The weights read literally in SI (PLANTS.md, "Which units the paper's weights are in").
      {"002", "CORi read in SI, steps", "quanser_cori_steps.json", "mae_m", "mm", 1e3, "0.2370", "Table III (rig)",
       "", "cori-si"},
      {"002", "CORi read in SI, steps, Km +10 %", "quanser_cori_steps_km110.json", "mae_m", "mm", 1e3, "", "", "",
       "cori-si"},
      {"002", "CREM read in SI, steps", "quanser_crem_steps.json", "mae_m", "mm", 1e3, "1.1722", "Table III (rig)", "",
       "crem-si"},
      {"002", "CREM read in SI, steps, Km +10 %", "quanser_crem_steps_km110.json", "mae_m", "mm", 1e3, "", "", "",
       "crem-si"},
  };

  json out = json::array();
  std::map<std::string, std::unique_ptr<sim::BatchRun>> runs;
  for (const auto& r : rows) {
    const std::string key = r.example + "@" + r.window_start + "@" + r.design;
    if (!runs.count(key)) {
      std::ifstream f(dir + "/" + r.example);
      if (!f) {
        std::cerr << "maglev-lab: cannot open '" << dir << "/" << r.example << "' (use --examples DIR)\n";
        return 2;
      }
      json doc = json::parse(f);
      if (!r.window_start.empty()) doc["metrics_window"] = {{"start_s", std::stod(r.window_start)}};
      if (!r.design.empty()) doc["controller"]["from_paper"] = r.design;
      try {
        runs[key] = std::make_unique<sim::BatchRun>(sim::run_batch(doc));
      } catch (const config::ConfigError& e) {
        std::cerr << r.example << ": " << e.what() << "\n";
        return 1;
      }
    }
    const double v = metric_value(*runs[key], r.metric) * r.scale;
    out.push_back({{"paper", r.paper}, {"experiment", r.experiment}, {"example", r.example},
                   {"design", r.design.empty() ? json(nullptr) : json(r.design)}, {"metric", r.metric},
                   {"unit", r.unit}, {"simulation", std::isfinite(v) ? json(v) : json(nullptr)},
                   {"paper_value", r.paper_value}, {"note", r.note},
                   {"metrics_window_start_s", r.window_start.empty() ? json(nullptr) : json(std::stod(r.window_start))}});
  }
  if (!markdown) {
    std::cout << json{{"rows", out}}.dump(2) << "\n";
    return 0;
  }
  std::cout << "| seed | experiment (example) | metric | simulation | paper | note |\n|---|---|---|---|---|---|\n";
  for (const auto& r : out) {
    char buf[64];
    if (r["simulation"].is_null()) std::snprintf(buf, sizeof buf, "n/a");
    else std::snprintf(buf, sizeof buf, "%.4g", r["simulation"].get<double>());
    std::string metric = r["metric"].get<std::string>();
    if (!r["unit"].get<std::string>().empty() && r["unit"] != "m") metric += " (" + r["unit"].get<std::string>() + ")";
    if (!r["metrics_window_start_s"].is_null()) metric += ", t ≥ " + r["metrics_window_start_s"].dump() + " s";
    std::cout << "| " << r["paper"].get<std::string>() << " | " << r["experiment"].get<std::string>() << " (`"
              << r["example"].get<std::string>() << "`" << (r["design"].is_null() ? "" : " with `" + r["design"].get<std::string>() + "`")
              << ") | " << metric << " | " << buf << " | "
              << (r["paper_value"].get<std::string>().empty() ? "–" : r["paper_value"].get<std::string>()) << " | "
              << r["note"].get<std::string>() << " |\n";
  }
  return 0;
}

}  // namespace maglev::cli
