# maglev_control_config: reads the controller and reference parts of an experiment
# document (nlohmann-json) into the core's objects. Kept apart so that the core stays Eigen-only.
file(GLOB MAGLEV_CONFIG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(maglev_control_config STATIC ${MAGLEV_CONFIG_SOURCES})
target_include_directories(maglev_control_config PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(maglev_control_config PUBLIC maglev_control nlohmann_json::nlohmann_json
                      PRIVATE maglev_warnings)
