// Where the tests find the source tree and the programs they run. The paths are compiled into
// one small generated file of the build tree (test_paths.cpp, see tests/CMakeLists.txt), not
// into every test's object files through -D: an absolute path in a compiler command line or in
// the preprocessed text makes every object differ between two clones of the repository, and
// ccache then cannot reuse one clone's objects for another (README.md, "Tests").
#pragma once

namespace maglev_test {
const char* source_dir();          // the repository (examples/, migrations/, docs/)
const char* lab_bin();             // build/<tree>/server/maglev-lab
const char* rig_emulator_bin();    // build/<tree>/hardware/emulator/maglev-rig-emulator
const char* version();             // MAGLEV_VERSION of the build
}  // namespace maglev_test

#define MAGLEV_SOURCE_DIR (::maglev_test::source_dir())
#define MAGLEV_LAB_BIN (::maglev_test::lab_bin())
#define MAGLEV_RIG_EMULATOR_BIN (::maglev_test::rig_emulator_bin())
#define MAGLEV_VERSION_FOR_TESTS (::maglev_test::version())
