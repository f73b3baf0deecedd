# Benchmarks (Google Benchmark). Not part of ./lab test: run ./lab bench (figures in BENCHMARKS.md).
find_package(benchmark REQUIRED)
add_executable(sim_benchmark sim_benchmark.cpp)
target_link_libraries(sim_benchmark PRIVATE maglev_sim maglev_test_paths benchmark::benchmark maglev_warnings)

# Load generator for the lab server (a client: Boost.Beast, not the server library); see
# bench/RESULTS-server.md for how it is run.
find_package(Boost 1.81 REQUIRED COMPONENTS system)
find_package(Threads REQUIRED)
add_executable(load_generator load_generator.cpp)
target_link_libraries(load_generator PRIVATE Boost::system Threads::Threads nlohmann_json::nlohmann_json maglev_warnings)

# The SQLite store: saving a run and listing runs among 100,000 (Google Benchmark).
add_executable(store_benchmark store_benchmark.cpp)
target_link_libraries(store_benchmark PRIVATE maglev_server maglev_test_paths benchmark::benchmark maglev_warnings)

# Grading: 100 submissions × 5 plants × a 10 s experiment, in parallel (issue 7).
add_executable(grading_benchmark grading_benchmark.cpp)
target_link_libraries(grading_benchmark PRIVATE maglev_grading benchmark::benchmark maglev_warnings)

# The rig path: sample-in → command-out latency of RigPlant over maglev-rig-emulator's pty at
# 1 kHz, p50/p99/max over a 60 s PD run (a plain main; hardware/rig, hardware/emulator).
if(TARGET maglev_rig AND TARGET maglev_rig_emulator_lib)
  add_executable(rig_latency_benchmark rig_latency_benchmark.cpp)
  target_link_libraries(rig_latency_benchmark PRIVATE maglev_rig maglev_rig_emulator_lib maglev_server maglev_test_paths maglev_warnings)
endif()
