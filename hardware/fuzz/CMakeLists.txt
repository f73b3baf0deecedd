# libFuzzer target for the rig decoder. The main tree is built with g++, and libFuzzer needs
# clang, so the fuzzer is compiled by clang directly (custom command) in a non-sanitizer tree
# when a clang that can link -fsanitize=fuzzer is found. The test that runs it (rig_decoder_fuzz)
# is registered in tests/hardware/protocol/CMakeLists.txt (add_test needs enable_testing(),
# which the top level calls after add_subdirectory(hardware)).
find_program(MAGLEV_CLANG NAMES clang-14 clang)
if(MAGLEV_CLANG AND NOT MAGLEV_SANITIZE)
  set(probe_dir ${CMAKE_CURRENT_BINARY_DIR}/probe)
  file(MAKE_DIRECTORY ${probe_dir})
  file(WRITE ${probe_dir}/probe.c
    "#include <stddef.h>\n#include <stdint.h>\nint LLVMFuzzerTestOneInput(const uint8_t* d, size_t n);\n"
    "int LLVMFuzzerTestOneInput(const uint8_t* d, size_t n) { (void)d; (void)n; return 0; }\n")
  execute_process(COMMAND ${MAGLEV_CLANG} -fsanitize=fuzzer,address,undefined ${probe_dir}/probe.c
                          -o ${probe_dir}/probe
                  RESULT_VARIABLE probe_result OUTPUT_QUIET ERROR_QUIET)
  if(probe_result EQUAL 0)
    set(fuzz_bin ${CMAKE_CURRENT_BINARY_DIR}/bin/rig_decoder_fuzz)  # not next to the target of that name
    set(proto ${PROJECT_SOURCE_DIR}/hardware/protocol)
    add_custom_command(
      OUTPUT ${fuzz_bin}
      COMMAND ${MAGLEV_CLANG} -std=c99 -g -O1 -fno-omit-frame-pointer
              -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all
              -Wall -Wextra -Wpedantic -Wconversion -Werror
              -I${proto} ${CMAKE_CURRENT_SOURCE_DIR}/decoder_fuzz.c ${proto}/rig_protocol.c -o ${fuzz_bin}
      DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/decoder_fuzz.c ${proto}/rig_protocol.c ${proto}/rig_protocol.h
      COMMENT "Building the rig decoder fuzzer with clang (libFuzzer, ASan, UBSan)"
      VERBATIM)
    add_custom_target(rig_decoder_fuzz ALL DEPENDS ${fuzz_bin})
    set_property(TARGET rig_decoder_fuzz PROPERTY MAGLEV_FUZZ_BINARY ${fuzz_bin})
    file(MAKE_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}/bin ${CMAKE_CURRENT_BINARY_DIR}/work-corpus ${CMAKE_CURRENT_BINARY_DIR}/artifacts)
  else()
    message(STATUS "rig decoder fuzzer: ${MAGLEV_CLANG} cannot link -fsanitize=fuzzer (libclang-rt-14-dev?); skipped")
  endif()
endif()
