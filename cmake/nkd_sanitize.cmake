# SPDX-License-Identifier: MIT
# Sanitizer and fuzzing builds (issue 19). NKD_SANITIZE: every target with AddressSanitizer and
# UBSan (UB is an error, not a warning). NKD_FUZZ: the same plus libFuzzer's coverage
# instrumentation of the library, for the targets in tests/fuzz (clang only).
if(NKD_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "NKD_FUZZ needs clang (CXX=clang++), not ${CMAKE_CXX_COMPILER_ID}")
  endif()
  set(NKD_SANITIZE ON)
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()
if(NKD_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
