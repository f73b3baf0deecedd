# The maglev-lab command line. The HTTP/WebSocket server (maglev_server) joins this folder
# with the lab-server issue.
file(GLOB MAGLEV_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_executable(maglev-lab ${MAGLEV_CLI_SOURCES})
target_compile_definitions(maglev-lab PRIVATE MAGLEV_VERSION="${MAGLEV_VERSION}" MAGLEV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(maglev-lab PRIVATE maglev_sim maglev_control_config maglev_warnings)
