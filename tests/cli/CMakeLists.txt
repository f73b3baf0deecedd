# The maglev-lab command line, run as a user runs it.
add_executable(cli_tests cli_test.cpp)
target_link_libraries(cli_tests PRIVATE nlohmann_json::nlohmann_json GTest::gtest_main maglev_warnings)
target_compile_definitions(cli_tests PRIVATE
  MAGLEV_LAB_BIN="$<TARGET_FILE:maglev-lab>"
  MAGLEV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
add_dependencies(cli_tests maglev-lab)
gtest_discover_tests(cli_tests DISCOVERY_TIMEOUT 60)
