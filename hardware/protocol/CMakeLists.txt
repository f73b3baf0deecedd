# The rig wire codec (C99). The same rig_protocol.c is compiled into the AVR firmware
# (hardware/firmware/Makefile), so it stays plain C with its own warning flags: maglev_warnings
# carries C++-only flags (-Wold-style-cast, -Wnon-virtual-dtor, ...).
add_library(maglev_rig_protocol STATIC rig_protocol.c)
target_include_directories(maglev_rig_protocol PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
set_target_properties(maglev_rig_protocol PROPERTIES
  C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF POSITION_INDEPENDENT_CODE ON)
target_compile_options(maglev_rig_protocol PRIVATE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wstrict-prototypes -Wmissing-prototypes
  -Wimplicit-fallthrough
  $<$<BOOL:${MAGLEV_WERROR}>:-Werror>)

# The firmware's state machine (hardware/firmware/rig_logic.c, no AVR registers), built for the
# host so that tests/hardware/protocol can test the watchdog and range rules. It lives here
# because C is enabled in hardware/ (the firmware itself is built by avr-gcc, see
# hardware/firmware/Makefile and the firmware_build test).
add_library(maglev_rig_logic_host STATIC ${PROJECT_SOURCE_DIR}/hardware/firmware/rig_logic.c)
target_include_directories(maglev_rig_logic_host PUBLIC ${PROJECT_SOURCE_DIR}/hardware/firmware)
target_link_libraries(maglev_rig_logic_host PUBLIC maglev_rig_protocol)
set_target_properties(maglev_rig_logic_host PROPERTIES
  C_STANDARD 99 C_STANDARD_REQUIRED ON C_EXTENSIONS OFF POSITION_INDEPENDENT_CODE ON)
target_compile_options(maglev_rig_logic_host PRIVATE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wstrict-prototypes -Wmissing-prototypes
  -Wimplicit-fallthrough
  $<$<BOOL:${MAGLEV_WERROR}>:-Werror>)
