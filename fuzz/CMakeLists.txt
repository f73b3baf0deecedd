# The fuzz tree (./lab test builds it as build/fuzz with clang, -DMAGLEV_FUZZ=ON): the libFuzzer
# targets and only the libraries they need, every object built with AddressSanitizer,
# UndefinedBehaviorSanitizer and libFuzzer's coverage (the top-level CMakeLists sets the flags).
# docs/security.md, "Fuzzing", says what each target checks.
#
# Each target is a CTest test that runs it for MAGLEV_FUZZ_SECONDS from its committed seeds
# (fuzz/corpus/NAME) and every input that ever crashed it (fuzz/regressions/NAME, kept when the
# crash is fixed); new inputs go to the build tree's work corpus, never into the source tree, and
# a crash leaves its input in build/fuzz/fuzz/artifacts/NAME/. NAME_finds_the_planted_bug runs
# it with MAGLEV_FUZZ_PLANT=1 and passes only when the fuzzer finds the planted bug (see
# fuzz_common.h), so that each target is shown able to fail.
set(MAGLEV_FUZZ_SECONDS 20 CACHE STRING "seconds each fuzz target runs in ./lab test")
add_custom_target(maglev_fuzzers)

function(maglev_fuzzer name)
  cmake_parse_arguments(F "" "SEEDS" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${F_SOURCES})
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${F_LIBS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  add_dependencies(maglev_fuzzers ${name})
  set(seeds ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  if(F_SEEDS)
    set(seeds ${F_SEEDS})
  endif()
  set(regressions ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  set(work ${CMAKE_CURRENT_BINARY_DIR}/work/${name})
  set(artifacts ${CMAKE_CURRENT_BINARY_DIR}/artifacts/${name})
  set(planted ${CMAKE_CURRENT_BINARY_DIR}/planted/${name})
  file(MAKE_DIRECTORY ${seeds} ${regressions} ${work} ${artifacts} ${planted})
  set(env "MAGLEV_MIGRATIONS=${PROJECT_SOURCE_DIR}/migrations;ASAN_OPTIONS=detect_leaks=1:abort_on_error=0"
          "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1")
  add_test(NAME ${name}
           COMMAND ${name} -max_total_time=${MAGLEV_FUZZ_SECONDS} -seed=1 -timeout=20 -rss_limit_mb=3072
                   -print_final_stats=1 -artifact_prefix=${artifacts}/ ${work} ${seeds} ${regressions})
  set_tests_properties(${name} PROPERTIES TIMEOUT 300 ENVIRONMENT "${env}")
  add_test(NAME ${name}_finds_the_planted_bug
           COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/expect_planted_bug.sh ${CMAKE_CURRENT_BINARY_DIR}/${name}
                   -max_total_time=600 -seed=1 -use_value_profile=1 -timeout=20 -rss_limit_mb=3072
                   -artifact_prefix=${planted}/ ${planted} ${seeds})
  # It stops as soon as the bug is found (seconds, usually). -seed=1 does not make the search the
  # same every run (libFuzzer's schedule also follows the clock), so the time to reach it varies:
  # rig_decoder_fuzz, whose planted frame needs a valid CRC, once took over 300 s on a clean run
  # and 2-94 s in five runs beside a seed one byte and a CRC away from it
  # (hardware/fuzz/corpus/sample_seq_c0ffed.bin). The cap is generous.
  set_tests_properties(${name}_finds_the_planted_bug PROPERTIES TIMEOUT 720 ENVIRONMENT "${env};MAGLEV_FUZZ_PLANT=1")
endfunction()

maglev_fuzzer(rig_decoder_fuzz SOURCES ${PROJECT_SOURCE_DIR}/hardware/fuzz/decoder_fuzz.c LIBS maglev_rig_protocol
              SEEDS ${PROJECT_SOURCE_DIR}/hardware/fuzz/corpus)
maglev_fuzzer(http_fuzz SOURCES http_fuzz.cpp LIBS maglev_server)
maglev_fuzzer(experiment_fuzz SOURCES experiment_fuzz.cpp LIBS maglev_sim maglev_control_config)
maglev_fuzzer(design_fuzz SOURCES design_fuzz.cpp LIBS maglev_control_config)
maglev_fuzzer(assignment_fuzz SOURCES assignment_fuzz.cpp LIBS maglev_grading)
maglev_fuzzer(rig_file_fuzz SOURCES rig_file_fuzz.cpp LIBS maglev_rig)
maglev_fuzzer(server_config_fuzz SOURCES server_config_fuzz.cpp LIBS maglev_server)
maglev_fuzzer(lti_token_fuzz SOURCES lti_token_fuzz.cpp LIBS maglev_server)
maglev_fuzzer(station_hello_fuzz SOURCES station_hello_fuzz.cpp LIBS maglev_server)
maglev_fuzzer(station_message_fuzz SOURCES station_message_fuzz.cpp LIBS maglev_server)
