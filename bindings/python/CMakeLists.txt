# SPDX-License-Identifier: MIT
# The Python extension nkd._nkd (nanobind) over nkd_core and nkd_rt, and the shipped models as
# package data. Built by `pip install .` (scikit-build-core, the root pyproject.toml).
if(NOT NKD_WITH_EMBREE)
  message(FATAL_ERROR "NKD_PYTHON needs NKD_WITH_EMBREE (nkd.RayScene)")
endif()
find_package(Python 3.9 COMPONENTS Interpreter Development.Module REQUIRED)
# The nanobind of this Python (pip's isolated build environment is new each time: a cached path
# from an earlier build would point into a deleted folder).
execute_process(COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
                OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nkd_nanobind_dir RESULT_VARIABLE nkd_nanobind_rc)
if(NOT nkd_nanobind_rc EQUAL 0)
  message(FATAL_ERROR "NKD_PYTHON: ${Python_EXECUTABLE} has no nanobind (pip install nanobind)")
endif()
set(nanobind_DIR "${nkd_nanobind_dir}" CACHE PATH "nanobind's CMake folder" FORCE)
find_package(nanobind CONFIG REQUIRED)
nanobind_add_module(_nkd NB_STATIC src/nkd_module.cpp)
target_link_libraries(_nkd PRIVATE nkd_core nkd_rt)
if(SKBUILD)
  install(TARGETS _nkd LIBRARY DESTINATION nkd)
  install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/ DESTINATION nkd/models
          FILES_MATCHING PATTERN "*.nkdm" PATTERN "*.nkdm.json")
endif()
