// The design document of `maglev-lab design` (docs/cli.md): linearize a preset at an operating
// point (or take a given linear system) and compute the requested designs.
#pragma once

#include <nlohmann/json.hpp>

namespace maglev::config {

struct Experiment;   // experiment.h

// Runs every design of the document and returns the result as JSON. Throws ConfigError for a
// bad document (every problem with its path) and for a design that has no solution (the
// design's path and the reason).
nlohmann::json run_design(const nlohmann::json& document);

// The linear design behind a parsed experiment's controller, as the design preview shows it
// before a run: the gains K with their order, the closed-loop and observer poles as
// [re, im] pairs, the operating point. Null for a law without a linear design (PD, PID, ...).
// Designed state feedback and LQR + integral + observer report their design; the ecp-730's
// feedback linearization reports its linearized loop, whose error obeys s² + k2 s + k1, and its
// observer, s² + (h1 + c1) s + (h1 c1 + h2) (docs/controllers.md).
nlohmann::json design_summary(const Experiment& experiment);

}  // namespace maglev::config
