// The dtofsim command line: `dtofsim budget|run|plot|compare|keys|help ...` (CLI11).
#pragma once

namespace dtof::tb {

// Exit codes: 0 success, 2 bad input (command line, scene or output path),
// 1 internal failure, 128 + signal for a run stopped by SIGINT (its completed
// measurements written, "complete": false) or SIGTERM (nothing written).
int run_cli(int argc, char** argv);

// SIGINT/SIGTERM handling for the whole process; main() calls it first, so a
// signal in the first milliseconds gets the documented exit code and message.
void install_signal_handlers();

}  // namespace dtof::tb
