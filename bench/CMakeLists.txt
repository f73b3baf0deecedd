# Benchmarks (Google Benchmark). Not part of ./lab test: run ./lab bench (figures in BENCHMARKS.md).
find_package(benchmark REQUIRED)
add_executable(sim_benchmark sim_benchmark.cpp)
target_compile_definitions(sim_benchmark PRIVATE MAGLEV_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(sim_benchmark PRIVATE maglev_sim benchmark::benchmark maglev_warnings)
