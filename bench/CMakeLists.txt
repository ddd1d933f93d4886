# SPDX-License-Identifier: MIT
# Benchmark binaries (Google Benchmark). Timings live here, never in the tests.
add_executable(nkd_bench_build bench_build.cpp)
target_link_libraries(nkd_bench_build PRIVATE nkd_core benchmark::benchmark nkd_warnings)
target_compile_definitions(nkd_bench_build PRIVATE NKD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(NKD_WITH_FLANN)
  # Nearest neighbours against FLANN and nanoflann: the per-scene bench and the peers bench.
  foreach(b nn peers)
    add_executable(nkd_bench_${b} bench_${b}.cpp)
    target_link_libraries(nkd_bench_${b} PRIVATE nkd_app nkd_core flann::flann_cpp nanoflann::nanoflann
                          nlohmann_json::nlohmann_json nkd_warnings)
  endforeach()
endif()

if(TARGET nkd_rt)
  add_executable(nkd_bench_rt bench_rt.cpp)
  target_link_libraries(nkd_bench_rt PRIVATE nkd_app nkd_rt nlohmann_json::nlohmann_json nkd_warnings)
endif()

add_executable(nkd_bench_descent bench_descent.cpp)
target_include_directories(nkd_bench_descent PRIVATE ${PROJECT_SOURCE_DIR}/host/ref)
target_link_libraries(nkd_bench_descent PRIVATE nkd_app nkd_ref nlohmann_json::nlohmann_json nkd_warnings)

add_executable(nkd_bench_paths bench_paths.cpp)
target_link_libraries(nkd_bench_paths PRIVATE nkd_app nkd_core nlohmann_json::nlohmann_json nkd_warnings)

# Every neural op alone, device against reference (the op tests' cases, host/ref/op_cases.h).
add_executable(nkd_bench_ops bench_ops.cpp)
target_link_libraries(nkd_bench_ops PRIVATE nkd_ref benchmark::benchmark nkd_warnings)

# The surface VVH against the greedy VVH tree, query times per scene (issue 20 item 2).
add_executable(nkd_bench_svh bench_svh.cpp)
target_link_libraries(nkd_bench_svh PRIVATE nkd_app nkd_core nlohmann_json::nlohmann_json nkd_warnings)
