// The reference part of an experiment document → control::Reference.
#include "maglev/config/issues.h"

#include "maglev/config/experiment.h"

namespace maglev::config {

using control::Reference;

std::unique_ptr<Reference> parse_reference(const json& reference, double default_offset,
                                           json* expanded, const std::string& path,
                                           const std::string& u) {
  Issues issues;
  ObjectReader r(reference, path, issues);
  if (!r.ok()) issues.throw_if_any();
  static const std::vector<std::string> types{"constant", "steps", "sine", "square",
                                              "trapezoid", "ramp", "chirp", "prbs"};
  const std::string type = r.choice("type", types, std::nullopt);
  json out = {{"type", type}};
  std::unique_ptr<Reference> ref;
  auto num = [&](const std::string& key, std::optional<double> fallback, Range range = any()) {
    const double v = r.number(key, fallback, range);
    out[key] = v;
    return v;
  };
  auto build = [&](auto&& make) {
    if (!issues.empty()) return;
    try {
      ref = make();
    } catch (const control::ParameterError& e) {
      issues.add(path, &reference, e.what());
    }
  };

  if (type == "constant") {
    control::ConstantParams p;
    p.value = num("value" + u, default_offset);
    build([&] { return control::make_constant(p); });
  } else if (type == "steps") {
    control::StepsParams p;
    p.initial = num("initial" + u, default_offset);
    const json* steps = r.get("steps");
    json steps_out = json::array();
    if (!steps) {
      issues.add(r.child("steps"), nullptr, "is required: an array of {\"time_s\", \"value" + u + "\"}");
    } else if (!steps->is_array()) {
      issues.add(r.child("steps"), steps, "must be an array of {\"time_s\", \"value" + u + "\"}");
    } else {
      for (size_t i = 0; i < steps->size(); ++i) {
        ObjectReader s((*steps)[i], index_path(r.child("steps"), i), issues);
        if (!s.ok()) continue;
        control::Step st;
        st.time_s = s.number("time_s", std::nullopt, non_negative());
        st.value = s.number("value" + u, std::nullopt);
        s.finish();
        p.steps.push_back(st);
        steps_out.push_back({{"time_s", st.time_s}, {"value" + u, st.value}});
      }
    }
    out["steps"] = steps_out;
    build([&] { return control::make_steps(p); });
  } else if (type == "sine") {
    control::SineParams p;
    p.offset = num("offset" + u, default_offset);
    p.amplitude = num("amplitude" + u, std::nullopt);
    p.period_s = num("period_s", std::nullopt, positive());
    p.phase_rad = num("phase_rad", 0.0);
    build([&] { return control::make_sine(p); });
  } else if (type == "square") {
    control::SquareParams p;
    p.offset = num("offset" + u, default_offset);
    p.amplitude = num("amplitude" + u, std::nullopt);
    p.period_s = num("period_s", std::nullopt, positive());
    p.duty = num("duty", 0.5, {0.0, 1.0, true, true});
    build([&] { return control::make_square(p); });
  } else if (type == "trapezoid") {
    control::TrapezoidParams p;
    p.offset = num("offset" + u, default_offset);
    p.amplitude = num("amplitude" + u, std::nullopt);
    p.start_s = num("start_s", 0.0, non_negative());
    p.rise_s = num("rise_s", std::nullopt, positive());
    p.hold_s = num("hold_s", std::nullopt, non_negative());
    p.fall_s = num("fall_s", std::nullopt, positive());
    p.period_s = num("period_s", 0.0, non_negative());
    build([&] { return control::make_trapezoid(p); });
  } else if (type == "ramp") {
    control::RampParams p;
    p.offset = num("offset" + u, default_offset);
    p.slope_per_s = num("slope" + u + "_per_s", std::nullopt);
    p.start_s = num("start_s", 0.0, non_negative());
    const json* end = r.get("end_s");
    if (end) {
      p.end_s = ObjectReader::check_number(*end, r.child("end_s"), positive(), issues);
      out["end_s"] = p.end_s;
    }
    build([&] { return control::make_ramp(p); });
  } else if (type == "chirp") {
    control::ChirpParams p;
    p.offset = num("offset" + u, default_offset);
    p.amplitude = num("amplitude" + u, std::nullopt);
    p.f0_Hz = num("f0_Hz", std::nullopt, positive());
    p.f1_Hz = num("f1_Hz", std::nullopt, positive());
    p.duration_s = num("duration_s", std::nullopt, positive());
    const std::string method = r.choice("method", {"linear", "logarithmic"}, "linear");
    out["method"] = method;
    p.logarithmic = method == "logarithmic";
    build([&] { return control::make_chirp(p); });
  } else if (type == "prbs") {
    control::PrbsParams p;
    p.offset = num("offset" + u, default_offset);
    p.amplitude = num("amplitude" + u, std::nullopt);
    p.bit_period_s = num("bit_period_s", std::nullopt, positive());
    const auto order = r.integer("order", 9, 2, 20);
    const auto seed = r.integer("seed", 1, 0, (1LL << 53));
    out["order"] = order ? json(*order) : json();
    out["seed"] = seed ? json(*seed) : json();
    if (order) p.order = static_cast<int>(*order);
    if (seed) p.seed = static_cast<std::uint64_t>(*seed);
    build([&] { return control::make_prbs(p); });
  }
  r.finish();
  issues.throw_if_any();
  if (expanded) *expanded = out;
  return ref;
}

}  // namespace maglev::config
