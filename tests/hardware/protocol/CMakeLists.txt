# The rig wire codec (hardware/protocol) and the firmware's host-testable state machine
# (maglev_rig_logic_host: hardware/firmware/rig_logic.c, the same file the AVR build compiles,
# defined in hardware/protocol/CMakeLists.txt where C is enabled), in one executable.
# Test names start with "rig_protocol.".
add_executable(rig_protocol_tests rig_protocol_test.cpp firmware_logic_test.cpp)
target_link_libraries(rig_protocol_tests PRIVATE maglev_rig_logic_host maglev_rig_protocol maglev_test_paths
                      GTest::gtest_main maglev_warnings)
gtest_discover_tests(rig_protocol_tests TEST_PREFIX "rig_protocol." DISCOVERY_TIMEOUT 60)

# The decoder fuzzer runs in the fuzz tree (fuzz/CMakeLists.txt), with the other fuzz targets.

# The AVR firmware (hardware/firmware) built with avr-gcc into this build tree, and its flash and
# RAM use checked against the ATmega2560's 256 KiB and 8 KiB (release tree only).
find_program(MAGLEV_AVR_GCC avr-gcc)
find_program(MAGLEV_AVR_SIZE avr-size)
find_program(MAGLEV_MAKE NAMES make gmake)
if(MAGLEV_AVR_GCC AND MAGLEV_AVR_SIZE AND MAGLEV_MAKE AND NOT MAGLEV_SANITIZE)
  add_test(NAME firmware_build
           COMMAND ${MAGLEV_MAKE} -C ${PROJECT_SOURCE_DIR}/hardware/firmware size-check
                   BUILD=${PROJECT_BINARY_DIR}/firmware)
  set_tests_properties(firmware_build PROPERTIES TIMEOUT 300)
endif()
