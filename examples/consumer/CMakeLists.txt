# SPDX-License-Identifier: MIT
# A stand-alone project that uses an installed nkd: configure with
#   cmake -S examples/consumer -B build-consumer -DCMAKE_PREFIX_PATH=<nkd's install prefix>
cmake_minimum_required(VERSION 3.25)
project(nkd_consumer LANGUAGES CXX)
find_package(nkd 0.1 REQUIRED)
add_executable(nkd_consumer main.cpp)
target_link_libraries(nkd_consumer PRIVATE nkd::core nkd::rt)
