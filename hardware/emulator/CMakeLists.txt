# maglev-rig-emulator: a rig on a pseudo-terminal that runs the simulated twin (sim::SimulatedRig)
# in real time and speaks the rig protocol like the firmware. maglev_rig_emulator_lib is the
# emulator itself (tests run it in-process); the executable is its command line (docs/rig.md).
find_package(Threads REQUIRED)
file(GLOB MAGLEV_RIG_EMULATOR_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
list(REMOVE_ITEM MAGLEV_RIG_EMULATOR_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp)
add_library(maglev_rig_emulator_lib STATIC ${MAGLEV_RIG_EMULATOR_SOURCES})
target_include_directories(maglev_rig_emulator_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# header-only maglev/rig/termios_speed.h, shared with the rig link
target_include_directories(maglev_rig_emulator_lib PRIVATE ${PROJECT_SOURCE_DIR}/hardware/rig/include)
target_link_libraries(maglev_rig_emulator_lib PUBLIC maglev_sim maglev_rig_protocol Threads::Threads
                      PRIVATE maglev_warnings)

add_executable(maglev-rig-emulator ${CMAKE_CURRENT_SOURCE_DIR}/src/main.cpp)
target_link_libraries(maglev-rig-emulator PRIVATE maglev_rig_emulator_lib maglev_warnings)
