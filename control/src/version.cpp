#include "maglev/control/version.h"

namespace maglev {

// MAGLEV_VERSION is defined for this one source file only (control/CMakeLists.txt), so that a
// new version rebuilds one object.
const char* software_version() { return MAGLEV_VERSION; }

}  // namespace maglev
