# SPDX-License-Identifier: MIT
# Install and consume (issue 17): headers, the static libraries (position-independent, so a shared
# library or a Python extension can link them), nkd and nkd-train, the kernels' sources, the
# shipped models, and nkdConfig.cmake with the targets nkd::core and nkd::rt. A consumer:
#   find_package(nkd REQUIRED)  target_link_libraries(app PRIVATE nkd::core nkd::rt)
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(NKD_CONFIG_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/nkd)
set(nkd_targets nkd_core)
if(TARGET nkd_rt)
  list(APPEND nkd_targets nkd_rt)
endif()
set_target_properties(nkd_core PROPERTIES EXPORT_NAME core)
if(TARGET nkd_rt)
  set_target_properties(nkd_rt PROPERTIES EXPORT_NAME rt)
endif()

install(TARGETS ${nkd_targets} EXPORT nkdTargets
        ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
        INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
if(TARGET nkd)
  install(TARGETS nkd RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
if(TARGET nkd-train)
  install(TARGETS nkd-train RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endif()
install(DIRECTORY ${PROJECT_SOURCE_DIR}/host/include/nkd DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY ${PROJECT_SOURCE_DIR}/kernels/ DESTINATION ${CMAKE_INSTALL_DATADIR}/nkd/kernels
        FILES_MATCHING PATTERN "*.cl" PATTERN "*.clh" PATTERN "*.h" PATTERN "README.md")
install(DIRECTORY ${PROJECT_SOURCE_DIR}/models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/nkd/models)

install(EXPORT nkdTargets NAMESPACE nkd:: DESTINATION ${NKD_CONFIG_DIR})
configure_package_config_file(${PROJECT_SOURCE_DIR}/cmake/nkdConfig.cmake.in ${PROJECT_BINARY_DIR}/nkdConfig.cmake
                              INSTALL_DESTINATION ${NKD_CONFIG_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/nkdConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/nkdConfig.cmake ${PROJECT_BINARY_DIR}/nkdConfigVersion.cmake
        DESTINATION ${NKD_CONFIG_DIR})
