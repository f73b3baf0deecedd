# maglev_rig: the server's side of a physical rig: the rig config file (rig_config.h), the serial
# transport on a device or pseudo-terminal (serial_link.h) and the rig driver, a control::Plant
# paced by the rig's own samples (rig_plant.h). docs/rig.md describes all three.
find_package(Boost 1.81 REQUIRED COMPONENTS system)
find_package(Threads REQUIRED)
if(NOT TARGET maglev_rig_protocol)
  message(FATAL_ERROR "hardware/rig needs the target maglev_rig_protocol (hardware/protocol)")
endif()
file(GLOB MAGLEV_RIG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(maglev_rig STATIC ${MAGLEV_RIG_SOURCES})
target_include_directories(maglev_rig PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(maglev_rig PUBLIC maglev_control maglev_control_config maglev_rig_protocol
                      nlohmann_json::nlohmann_json Boost::system Threads::Threads
                      PRIVATE maglev_warnings)
