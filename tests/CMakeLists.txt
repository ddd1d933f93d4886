# SPDX-License-Identifier: MIT
include(GoogleTest)
add_library(nkd_test_support STATIC support/test_support.cpp)
target_include_directories(nkd_test_support PUBLIC support)
target_link_libraries(nkd_test_support PUBLIC nkd_core GTest::gtest)
target_compile_definitions(nkd_test_support PRIVATE NKD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# One gtest executable per folder, discovered into ctest with a label.
function(nkd_test_suite name label)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}/*.cpp)
  if(NOT srcs)
    return()
  endif()
  add_executable(nkd_tests_${name} ${srcs})
  target_link_libraries(nkd_tests_${name} PRIVATE nkd_test_support GTest::gtest_main nkd_warnings ${ARGN})
  gtest_discover_tests(nkd_tests_${name}
    WORKING_DIRECTORY ${PROJECT_SOURCE_DIR}
    PROPERTIES LABELS ${label} ENVIRONMENT "POCL_CACHE_DIR=${PROJECT_BINARY_DIR}/pocl_cache"
    DISCOVERY_TIMEOUT 60)
endfunction()

nkd_test_suite(core cpu)
nkd_test_suite(geometry cpu)
nkd_test_suite(io cpu TinyGLTF::TinyGLTF)
nkd_test_suite(kdtree cpu)
if(NKD_WITH_FLANN)
  nkd_test_suite(query cpu flann::flann_cpp nanoflann::nanoflann)
endif()
nkd_test_suite(neural opencl nkd_ref)
if(TARGET nkd_trainer)
  nkd_test_suite(trainer opencl nkd_trainer)
endif()

# The Python bindings (pyopencl + numpy) as one ctest entry; skipped (77) without their venv.
add_test(NAME python_bindings COMMAND ${PROJECT_SOURCE_DIR}/scripts/python_tests.sh ${PROJECT_BINARY_DIR})
set_tests_properties(python_bindings PROPERTIES LABELS python SKIP_RETURN_CODE 77 TIMEOUT 600)
if(TARGET nkd_rt)
  nkd_test_suite(api opencl nkd_rt nlohmann_json::nlohmann_json)
  nkd_test_suite(bvh cpu nkd_rt nlohmann_json::nlohmann_json)
  # The rays again on the portable (unfused) triangle test, which FMA machines otherwise skip.
  add_test(NAME bvh_without_fma COMMAND nkd_tests_bvh
           --gtest_filter=BvhTraverse.*:Pathological.*:BvhEmbreeScene.HitsEqualEmbreesOnTheDefaultScene:PathTracer.*)
  set_tests_properties(bvh_without_fma PROPERTIES LABELS cpu ENVIRONMENT NKD_NO_FMA=1 WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
endif()

# Bad command lines and files against the nkd binary (issue 19): clear errors, no crash or hang.
find_package(Python3 COMPONENTS Interpreter)
if(TARGET nkd AND Python3_Interpreter_FOUND)
  add_test(NAME cli_bad_inputs COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/cli/bad_inputs.py $<TARGET_FILE:nkd>)
  set_tests_properties(cli_bad_inputs PROPERTIES LABELS cpu TIMEOUT 600)
  # Every output of nkd (trees, query answers, renders) against SHA-256 sums recorded before the
  # refactors of the neural layer (issue 17).
  add_test(NAME cli_golden_outputs COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/tests/cli/golden_outputs.py
                                           $<TARGET_FILE:nkd>)
  set_tests_properties(cli_golden_outputs PROPERTIES LABELS opencl TIMEOUT 600
                       ENVIRONMENT "POCL_CACHE_DIR=${PROJECT_BINARY_DIR}/pocl_cache")
endif()

# No function in host/ or kernels/ longer than 80 lines unless its file says why (issue 17); the
# second run, at 20 lines, must fail, so the reader is seen to find functions at all.
if(Python3_Interpreter_FOUND)
  add_test(NAME function_lengths COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/function_lengths.py)
  add_test(NAME function_lengths_finds_functions
           COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/scripts/function_lengths.py --limit 20)
  set_tests_properties(function_lengths function_lengths_finds_functions PROPERTIES LABELS cpu)
  set_tests_properties(function_lengths_finds_functions PROPERTIES WILL_FAIL TRUE)
endif()
