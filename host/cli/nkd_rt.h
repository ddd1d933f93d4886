// SPDX-License-Identifier: MIT
// nkd render and nkd trace (ray tracing, needs Embree).
#pragma once

namespace nkd::cli {
int cmd_render(int argc, char** argv);
int cmd_trace(int argc, char** argv);
extern const char* kRtCommands;  ///< usage lines, printed with nkd's commands
extern const char* kRtNotes;     ///< details, printed after nkd's own
}  // namespace nkd::cli
