# The server's side of the physical rig (hardware/rig) and the rig emulator (hardware/emulator):
# config parsing, the whole rig path over the emulator on a pseudo-terminal (in-process and as a
# child process), fault handling. Test names start with "rig.".
file(GLOB RIG_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(rig_tests ${RIG_TEST_SOURCES})
target_link_libraries(rig_tests PRIVATE maglev_rig maglev_rig_emulator_lib maglev_sim maglev_test_paths GTest::gtest_main
                      maglev_warnings)
add_dependencies(rig_tests maglev-rig-emulator)
# The timing tests run the emulator in real time: one at a time, so that they do not load each
# other on a small machine.
gtest_discover_tests(rig_tests TEST_PREFIX "rig." DISCOVERY_TIMEOUT 60 PROPERTIES RUN_SERIAL TRUE)
