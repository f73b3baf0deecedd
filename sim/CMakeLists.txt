# maglev_sim: the simulated rigs. The true nonlinear plant of each preset integrated with
# SUNDIALS (ARKODE) between samples, travel limits as root-found events, non-idealities.
find_package(SUNDIALS 6.4 REQUIRED COMPONENTS arkode nvecserial)
file(GLOB MAGLEV_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(maglev_sim STATIC ${MAGLEV_SIM_SOURCES})
target_include_directories(maglev_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(maglev_sim PUBLIC maglev_control maglev_control_config
                      PRIVATE SUNDIALS::arkode SUNDIALS::nvecserial maglev_warnings)
