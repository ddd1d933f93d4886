# SPDX-License-Identifier: MIT
add_library(nkd_trainer STATIC dataset.cpp train_loop.cpp)
target_include_directories(nkd_trainer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(nkd_trainer PUBLIC nkd_core PRIVATE nlohmann_json::nlohmann_json nkd_warnings)

add_executable(nkd-train main.cpp)
target_link_libraries(nkd-train PRIVATE nkd_trainer nkd_app nlohmann_json::nlohmann_json nkd_warnings)
