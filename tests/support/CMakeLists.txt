# maglev_test_paths: the source tree's and the built programs' absolute paths for the tests and
# benchmarks, in one generated object file (see test_paths.h for why not -D on every file).
configure_file(test_paths.cpp.in ${CMAKE_CURRENT_BINARY_DIR}/test_paths.cpp.in @ONLY)
file(GENERATE OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/test_paths.cpp INPUT ${CMAKE_CURRENT_BINARY_DIR}/test_paths.cpp.in)
add_library(maglev_test_paths STATIC ${CMAKE_CURRENT_BINARY_DIR}/test_paths.cpp)
target_include_directories(maglev_test_paths PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
