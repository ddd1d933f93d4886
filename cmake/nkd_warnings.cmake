# SPDX-License-Identifier: MIT
# One INTERFACE target carrying the project's warning flags; our targets link it privately.
add_library(nkd_warnings INTERFACE)
target_compile_options(nkd_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow)
if(NKD_WARNINGS_AS_ERRORS)
  target_compile_options(nkd_warnings INTERFACE -Werror)
endif()
