# hardware/: the physical rig. protocol/ is the wire codec (C99, also compiled into the AVR
# firmware of firmware/, which is built by its own toolchain, not by this tree); rig/ is the
# server's side (serial transport, rig config, the rig driver Plant); emulator/ is
# maglev-rig-emulator, a rig on a pseudo-terminal that runs the simulated twin.
enable_language(C)
foreach(part protocol rig emulator fuzz)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
