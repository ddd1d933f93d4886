# SPDX-License-Identifier: MIT
# libFuzzer targets, one per file reader (issue 19). Built with NKD_FUZZ=ON by clang; run by
# scripts/fuzz.sh with the seed corpus in tests/fuzz/corpus/<target>.
foreach(target gltf npy tree model)
  add_executable(nkd_fuzz_${target} fuzz_${target}.cpp)
  target_link_libraries(nkd_fuzz_${target} PRIVATE nkd_core)
  target_link_options(nkd_fuzz_${target} PRIVATE -fsanitize=fuzzer)
  target_compile_options(nkd_fuzz_${target} PRIVATE -fsanitize=fuzzer)
endforeach()
