# SPDX-License-Identifier: MIT
include(GNUInstallDirs)
file(GLOB_RECURSE NKD_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
# Ray tracing (BVH, Embree, path tracer) is its own library: it needs Embree.
list(FILTER NKD_CORE_SOURCES EXCLUDE REGEX "/src/(bvh|render)/")
file(GLOB NKD_KERNEL_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/kernels/*.cl ${PROJECT_SOURCE_DIR}/kernels/*.clh
     ${PROJECT_SOURCE_DIR}/kernels/*.h)
nkd_embed_kernels(${CMAKE_CURRENT_BINARY_DIR}/nkd_kernel_sources.cpp ${NKD_KERNEL_FILES})
add_library(nkd_core STATIC ${NKD_CORE_SOURCES} ${CMAKE_CURRENT_BINARY_DIR}/nkd_kernel_sources.cpp)
add_library(nkd::core ALIAS nkd_core)
target_include_directories(nkd_core PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
                                           $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# kernels/nkd_constants.h: the constants the kernels and the host share (C and OpenCL C).
target_include_directories(nkd_core PRIVATE ${PROJECT_SOURCE_DIR}/kernels)
target_compile_features(nkd_core PUBLIC cxx_std_17)
target_compile_definitions(nkd_core PUBLIC CL_TARGET_OPENCL_VERSION=120)
target_link_libraries(nkd_core PUBLIC glm::glm Threads::Threads OpenCL::OpenCL OpenCL::Headers
                      PRIVATE TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json $<BUILD_INTERFACE:nkd_warnings>)
target_include_directories(nkd_core SYSTEM PRIVATE /usr/include/stb)
target_compile_definitions(nkd_core PRIVATE NKD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The install prefix's models (bundled_model_path), on the one file that reads it, so a new prefix
# (pip builds into a new one each time) recompiles that file only.
set_source_files_properties(src/neural/model.cpp PROPERTIES COMPILE_DEFINITIONS
                            NKD_DATA_DIR="${CMAKE_INSTALL_FULL_DATADIR}/nkd")

if(NKD_WITH_EMBREE)
  file(GLOB NKD_RT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/bvh/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/src/render/*.cpp)
  add_library(nkd_rt STATIC ${NKD_RT_SOURCES})
  add_library(nkd::rt ALIAS nkd_rt)
  target_link_libraries(nkd_rt PUBLIC nkd_core PRIVATE embree nlohmann_json::nlohmann_json $<BUILD_INTERFACE:nkd_warnings>)
  target_include_directories(nkd_rt SYSTEM PRIVATE /usr/include/stb)
endif()

# Position-independent, so a shared library or the Python extension can link them.
set_target_properties(nkd_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
if(TARGET nkd_rt)
  set_target_properties(nkd_rt PROPERTIES POSITION_INDEPENDENT_CODE ON)
endif()

# nkd_app: the command-line helpers of nkd, nkd-train and the benches (flag parser, the flags'
# readers); built only for what links it, never installed.
add_library(nkd_app STATIC EXCLUDE_FROM_ALL app/args.cpp)
target_include_directories(nkd_app PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/app/include)
target_link_libraries(nkd_app PUBLIC nkd_core PRIVATE nkd_warnings)

if(NKD_BUILD_CLI)
add_executable(nkd cli/nkd_main.cpp $<$<BOOL:${NKD_WITH_EMBREE}>:cli/nkd_rt.cpp>)
target_link_libraries(nkd PRIVATE nkd_app nkd_core nlohmann_json::nlohmann_json nkd_warnings)
if(NKD_WITH_EMBREE)
  target_link_libraries(nkd PRIVATE nkd_rt)
  target_compile_definitions(nkd PRIVATE NKD_WITH_EMBREE=1)
endif()
target_compile_definitions(nkd PRIVATE NKD_SOURCE_DIR="${PROJECT_SOURCE_DIR}" NKD_DATA_DIR="${CMAKE_INSTALL_FULL_DATADIR}/nkd")
endif()

# CPU reference of every kernel (plain loops, double), used by the tests and the trainer's checks.
file(GLOB NKD_REF_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ref/*.cpp)
add_library(nkd_ref STATIC EXCLUDE_FROM_ALL ${NKD_REF_SOURCES})
target_include_directories(nkd_ref PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/ref)
target_link_libraries(nkd_ref PUBLIC nkd_core PRIVATE nkd_warnings)
