// The software version of this build (the project's version in CMakeLists.txt): stored with
// every run and grade, and shown by `maglev-lab --version`, /healthz and the Server header.
#pragma once

namespace maglev {

const char* software_version();

}  // namespace maglev
