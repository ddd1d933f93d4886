# SPDX-License-Identifier: MIT
# nkd_embed_kernels(<out.cpp> <files...>): writes a {name, source} table of the kernels/*.cl and
# *.clh files into a generated .cpp, rebuilt whenever one of them changes. The .cl files stay
# plain OpenCL C so pyopencl and offline compilers read them unchanged.
function(nkd_embed_kernels out)
  set(files ${ARGN})
  string(REPLACE ";" "|" joined "${files}")  # a ';' would split the command line
  add_custom_command(
    OUTPUT ${out}
    COMMAND ${CMAKE_COMMAND} -DOUT=${out} "-DFILES=${joined}" -P ${PROJECT_SOURCE_DIR}/cmake/nkd_embed_kernels_run.cmake
    VERBATIM
    DEPENDS ${files} ${PROJECT_SOURCE_DIR}/cmake/nkd_embed_kernels_run.cmake
    COMMENT "Embedding OpenCL kernels")
endfunction()
