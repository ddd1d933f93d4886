# SPDX-License-Identifier: MIT
file(GLOB_RECURSE NKD_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
file(GLOB NKD_KERNEL_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/kernels/*.cl ${PROJECT_SOURCE_DIR}/kernels/*.clh)
nkd_embed_kernels(${CMAKE_CURRENT_BINARY_DIR}/nkd_kernel_sources.cpp ${NKD_KERNEL_FILES})
add_library(nkd_core STATIC ${NKD_CORE_SOURCES} ${CMAKE_CURRENT_BINARY_DIR}/nkd_kernel_sources.cpp)
add_library(nkd::core ALIAS nkd_core)
target_include_directories(nkd_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_compile_features(nkd_core PUBLIC cxx_std_17)
target_compile_definitions(nkd_core PUBLIC CL_TARGET_OPENCL_VERSION=120)
target_link_libraries(nkd_core PUBLIC glm::glm Threads::Threads OpenCL::OpenCL OpenCL::Headers PRIVATE TinyGLTF::TinyGLTF nlohmann_json::nlohmann_json nkd_warnings)
target_include_directories(nkd_core SYSTEM PRIVATE /usr/include/stb)
target_compile_definitions(nkd_core PRIVATE NKD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

add_executable(nkd cli/nkd_main.cpp)
target_link_libraries(nkd PRIVATE nkd_core nlohmann_json::nlohmann_json nkd_warnings)
target_compile_definitions(nkd PRIVATE NKD_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

# CPU reference of every kernel (plain loops, double), used by the tests and the trainer's checks.
file(GLOB NKD_REF_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ref/*.cpp)
add_library(nkd_ref STATIC ${NKD_REF_SOURCES})
target_include_directories(nkd_ref PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/ref)
target_link_libraries(nkd_ref PUBLIC nkd_core PRIVATE nkd_warnings)
