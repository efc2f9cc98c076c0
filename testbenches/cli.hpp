// The dtofsim command line: `dtofsim budget|run|plot|compare|keys|help ...` (CLI11).
#pragma once

namespace dtof::tb {

// Exit codes: 0 success, 2 bad input (command line, scene or output path),
// 1 internal failure, 128 + signal for a run stopped by SIGINT (its completed
// measurements written, "complete": false) or SIGTERM (nothing written).
int run_cli(int argc, char** argv);

}  // namespace dtof::tb
