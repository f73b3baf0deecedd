# The grading engine (grading/): rubrics with known outcomes, refusals, the student view, batches.
file(GLOB GRADING_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(grading_tests ${GRADING_TEST_SOURCES})
target_link_libraries(grading_tests PRIVATE maglev_grading maglev_test_paths GTest::gtest_main maglev_warnings)
gtest_discover_tests(grading_tests DISCOVERY_TIMEOUT 60)
