# maglev_control: the controller core. Depends on Eigen only.
file(GLOB MAGLEV_CONTROL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(maglev_control STATIC ${MAGLEV_CONTROL_SOURCES})
target_include_directories(maglev_control PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(maglev_control PUBLIC Eigen3::Eigen PRIVATE maglev_warnings)
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/src/version.cpp PROPERTIES
                            COMPILE_DEFINITIONS MAGLEV_VERSION="${MAGLEV_VERSION}")
