# One test executable per library; every TEST is discovered as its own CTest test.
file(GLOB CONTROL_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/control/*.cpp)
add_executable(control_tests ${CONTROL_TEST_SOURCES})
target_link_libraries(control_tests PRIVATE maglev_control GTest::gtest_main maglev_warnings)
gtest_discover_tests(control_tests DISCOVERY_TIMEOUT 60)

file(GLOB CONFIG_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/config/*.cpp)
add_executable(config_tests ${CONFIG_TEST_SOURCES})
target_link_libraries(config_tests PRIVATE maglev_control_config GTest::gtest_main maglev_warnings)
gtest_discover_tests(config_tests DISCOVERY_TIMEOUT 60)

# The command line, run as a user runs it.
add_subdirectory(cli)

