// The dtofsim command line: `dtofsim budget|run SCENE [options]`.
#pragma once

namespace dtof::tb {

// Exit codes: 0 success, 2 bad input (usage or scene), 1 internal failure,
// 128 + signal for a run stopped by SIGINT/SIGTERM (nothing written).
int run_cli(int argc, char** argv);

}  // namespace dtof::tb
