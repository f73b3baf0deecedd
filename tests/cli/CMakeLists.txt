# The maglev-lab command line, run as a user runs it.
add_executable(cli_tests cli_test.cpp)
target_link_libraries(cli_tests PRIVATE nlohmann_json::nlohmann_json maglev_test_paths GTest::gtest_main maglev_warnings)
add_dependencies(cli_tests maglev-lab)
gtest_discover_tests(cli_tests DISCOVERY_TIMEOUT 60)
