// The design document of `maglev-lab design` (docs/cli.md): linearize a preset at an operating
// point (or take a given linear system) and compute the requested designs.
#pragma once

#include <nlohmann/json.hpp>

namespace maglev::config {

// Runs every design of the document and returns the result as JSON. Throws ConfigError for a
// bad document (every problem with its path) and for a design that has no solution (the
// design's path and the reason).
nlohmann::json run_design(const nlohmann::json& document);

}  // namespace maglev::config
