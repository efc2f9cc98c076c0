// `dtofsim spads`: the files and the report of a SPAD study (testbenches/spad_study.hpp).
#pragma once

#include <string>

#include "spad_study.hpp"

namespace dtof::tb {

// activity.csv: per bin, the SPADs' mean active fraction and its stderr,
// and the steady state (the same on every row).
std::string activity_csv(const SpadStudy& study);
// first_detection.csv: per bin, the fraction of SPAD windows that first
// detect in it, the free-running reference, and the exact stationary value.
std::string first_detection_csv(const SpadStudy& study);
// What the study found, against the steady state and the reference, with
// the standard errors and the run time.
std::string spad_study_text(const SpadStudy& study, const std::string& start_state);

}  // namespace dtof::tb
