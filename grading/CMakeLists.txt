# maglev_grading: automatic grading by measurement (issue 7). An assignment spec (JSON) with a
# rubric and hidden test plants; a submitted controller is run by the same core on the simulated
# rig (maglev_sim) on the nominal plant and every hidden variant, and scored. Batch grading of
# many submissions runs in parallel on a small thread pool. docs/grading.md documents both.
find_package(Threads REQUIRED)
file(GLOB MAGLEV_GRADING_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(maglev_grading STATIC ${MAGLEV_GRADING_SOURCES})
target_include_directories(maglev_grading PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(maglev_grading PUBLIC maglev_sim maglev_control_config nlohmann_json::nlohmann_json
                      Threads::Threads PRIVATE maglev_warnings)
