# One test executable per library; every TEST is discovered as its own CTest test.
file(GLOB CONTROL_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/control/*.cpp)
add_executable(control_tests ${CONTROL_TEST_SOURCES})
target_link_libraries(control_tests PRIVATE maglev_control GTest::gtest_main maglev_warnings)
gtest_discover_tests(control_tests DISCOVERY_TIMEOUT 60)

file(GLOB CONFIG_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/config/*.cpp)
add_executable(config_tests ${CONFIG_TEST_SOURCES})
target_link_libraries(config_tests PRIVATE maglev_control_config GTest::gtest_main maglev_warnings)
gtest_discover_tests(config_tests DISCOVERY_TIMEOUT 60)

add_subdirectory(grading)

# The physical rig (hardware/): protocol codec, transport, driver, emulator.
foreach(part protocol rig)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/hardware/${part}/CMakeLists.txt)
    add_subdirectory(hardware/${part})
  endif()
endforeach()

# The command line, run as a user runs it.
add_subdirectory(cli)

file(GLOB SIM_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp)
add_executable(sim_tests ${SIM_TEST_SOURCES} ${CMAKE_CURRENT_SOURCE_DIR}/control/alloc_counter.cpp)
target_include_directories(sim_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/control)
target_link_libraries(sim_tests PRIVATE maglev_sim maglev_test_paths GTest::gtest_main maglev_warnings)
gtest_discover_tests(sim_tests DISCOVERY_TIMEOUT 60)

# mat_csv_compare FILE.mat FILE.csv (tests/support): a run's MAT file against its CSV export, bit
# for bit; trace_mat_test.cpp runs it, and so do the browser tests on the files they download.
add_executable(mat_csv_compare ${CMAKE_CURRENT_SOURCE_DIR}/support/mat_csv_compare.cpp)
target_link_libraries(mat_csv_compare PRIVATE PkgConfig::MATIO maglev_warnings)

file(GLOB SERVER_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/*.cpp)
add_executable(server_tests ${SERVER_TEST_SOURCES})
# libmatio: trace_mat_test.cpp reads the MAT files (tests/support/mat_csv.h).
target_link_libraries(server_tests PRIVATE maglev_server maglev_test_paths PkgConfig::MATIO GTest::gtest_main maglev_warnings)
# White-box tests of the store (store_test.cpp, sql_helper_test.cpp) read the server's private headers.
target_include_directories(server_tests PRIVATE ${PROJECT_SOURCE_DIR}/server/lib)
add_dependencies(server_tests maglev-lab mat_csv_compare)
# The store's tests run on SQLite and on PostgreSQL: a throwaway PostgreSQL cluster (Debian's
# postgresql-15 on a loopback port, tests/support/pg-cluster) is the CTest fixture "postgresql",
# started before the first test that needs it and stopped after the last; each test makes its
# own database on it (tests/support/postgresql.h).
set(MAGLEV_PG_STATE ${CMAKE_CURRENT_BINARY_DIR}/postgresql.state)
add_test(NAME postgresql_cluster_start COMMAND ${PROJECT_SOURCE_DIR}/tests/support/pg-cluster start ${MAGLEV_PG_STATE})
set_tests_properties(postgresql_cluster_start PROPERTIES FIXTURES_SETUP postgresql TIMEOUT 120)
add_test(NAME postgresql_cluster_stop COMMAND ${PROJECT_SOURCE_DIR}/tests/support/pg-cluster stop ${MAGLEV_PG_STATE})
set_tests_properties(postgresql_cluster_stop PROPERTIES FIXTURES_CLEANUP postgresql TIMEOUT 120)
gtest_discover_tests(server_tests DISCOVERY_TIMEOUT 60 NO_PRETTY_VALUES PROPERTIES ENVIRONMENT "MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations"
                     ENVIRONMENT_MODIFICATION "MAGLEV_TEST_POSTGRESQL_STATE=set:${MAGLEV_PG_STATE}"
                     FIXTURES_REQUIRED postgresql)

# Sessions on a physical rig over maglev-rig-emulator's pseudo-terminals. Serial: a server whose
# rig's pty went away (a test kills the emulator) retries its path every second, and the kernel
# hands the lowest free pty number to the next emulator that opens one, so two of these tests at
# once could talk to each other's rigs.
file(GLOB RIG_SERVER_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/rig/*.cpp)
add_executable(rig_server_tests ${RIG_SERVER_TEST_SOURCES})
target_include_directories(rig_server_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/server)
target_link_libraries(rig_server_tests PRIVATE maglev_server maglev_rig_emulator_lib maglev_test_paths GTest::gtest_main
                      maglev_warnings)
add_dependencies(rig_server_tests maglev-lab maglev-rig-emulator)
# cluster_station_test.cpp runs two servers on the PostgreSQL fixture's cluster, behind nginx.
gtest_discover_tests(rig_server_tests DISCOVERY_TIMEOUT 60 PROPERTIES RUN_SERIAL TRUE
                     ENVIRONMENT "MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations"
                     ENVIRONMENT_MODIFICATION "MAGLEV_TEST_POSTGRESQL_STATE=set:${MAGLEV_PG_STATE}"
                     FIXTURES_REQUIRED postgresql)

# Browser tests (tests/web): Debian's chromium driven by playwright-core against the real server
# on a loopback port. In the release tree only (the sanitizer tree would run the same page
# against a slower server); ./lab test builds web/dist and installs chromium first.
find_program(NODE_EXECUTABLE node)
if(NODE_EXECUTABLE AND NOT MAGLEV_SANITIZE)
  add_test(NAME web_browser_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/web/browser.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(web_browser_tests PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;MAGLEV_WEB_ROOT=${PROJECT_SOURCE_DIR}/web/dist;ARTIFACTS_DIR=${CMAKE_BINARY_DIR}/artifacts/web")
  # the course pages (issue 7): an instructor and a student, assignment to grade to CSV
  add_test(NAME web_course_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/web/courses.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(web_course_tests PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;MAGLEV_WEB_ROOT=${PROJECT_SOURCE_DIR}/web/dist;ARTIFACTS_DIR=${CMAKE_BINARY_DIR}/artifacts/web")
  # a run's downloads (issue 20): the CSV and the MAT file compared bit for bit by
  # mat_csv_compare, and the "Copy as Python" snippet run against the server with a token
  add_test(NAME web_download_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/web/downloads.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(web_download_tests PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_MAT_CSV_COMPARE=$<TARGET_FILE:mat_csv_compare>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;MAGLEV_WEB_ROOT=${PROJECT_SOURCE_DIR}/web/dist;ARTIFACTS_DIR=${CMAKE_BINARY_DIR}/artifacts/web")
  # the page's MLF1 decoder against the encoder's committed frame (no browser, no server)
  add_test(NAME web_frame_decoder COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/web/frames.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(web_frame_decoder PROPERTIES TIMEOUT 120)
  # LTI 1.3: the test LMS on its own (jose), then the lab as a tool against it (./lab test runs
  # npm ci in tests/lti first)
  add_test(NAME lti_test_platform COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/lti/platform_selftest.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/lti)
  set_tests_properties(lti_test_platform PROPERTIES TIMEOUT 120)
  add_test(NAME lti_launch_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/lti/launch.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/lti)
  set_tests_properties(lti_launch_tests PROPERTIES TIMEOUT 300 ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations")
  add_test(NAME lti_grade_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/lti/grades.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/lti)
  set_tests_properties(lti_grade_tests PROPERTIES TIMEOUT 400 ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;MAGLEV_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
  add_test(NAME lti_browser_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/lti/browser.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/lti)
  set_tests_properties(lti_browser_tests PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;MAGLEV_WEB_ROOT=${PROJECT_SOURCE_DIR}/web/dist;ARTIFACTS_DIR=${CMAKE_BINARY_DIR}/artifacts/web")
  # the admin page and the LMS parts of the course page (imports tests/lti's test LMS)
  add_test(NAME web_admin_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/web/admin.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/lti)
  set_tests_properties(web_admin_tests PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;MAGLEV_WEB_ROOT=${PROJECT_SOURCE_DIR}/web/dist;ARTIFACTS_DIR=${CMAKE_BINARY_DIR}/artifacts/web")
  # the whole LMS path in chromium: deep linking, the student's launch, submission, grade at the LMS,
  # and the lab inside the LMS's iframe with third-party cookies blocked
  add_test(NAME lti_deep_link_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/lti/deeplink.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}/tests/lti)
  set_tests_properties(lti_deep_link_tests PROPERTIES TIMEOUT 400 RUN_SERIAL TRUE ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;MAGLEV_WEB_ROOT=${PROJECT_SOURCE_DIR}/web/dist;ARTIFACTS_DIR=${CMAKE_BINARY_DIR}/artifacts/web")
  add_test(NAME web_rig_tests COMMAND ${NODE_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/web/rig.test.mjs
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(web_rig_tests PROPERTIES TIMEOUT 300 RUN_SERIAL TRUE ENVIRONMENT
    "MAGLEV_LAB_BIN=$<TARGET_FILE:maglev-lab>;MAGLEV_RIG_EMULATOR_BIN=$<TARGET_FILE:maglev-rig-emulator>;MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;MAGLEV_WEB_ROOT=${PROJECT_SOURCE_DIR}/web/dist;ARTIFACTS_DIR=${CMAKE_BINARY_DIR}/artifacts/web")
endif()

# Functions a reader can hold in mind (docs/architecture.md): none over 150 lines in the
# libraries; and the checker finds the fixture's long function (so that the first test can fail).
find_package(Python3 REQUIRED COMPONENTS Interpreter)
add_test(NAME function_lengths COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/function_lengths.py --limit 150
         control sim hardware grading server WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
add_test(NAME function_lengths_finds_a_long_function COMMAND ${Python3_EXECUTABLE}
         ${PROJECT_SOURCE_DIR}/scripts/function_lengths.py --limit 150 tests/support/long_function
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(function_lengths_finds_a_long_function PROPERTIES
                     PASS_REGULAR_EXPRESSION "too_long.cpp:5: too_long is 160 lines")
