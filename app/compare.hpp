// `dtofsim compare DIR_A DIR_B`: the figures of two runs side by side, their
// differences B - A and whether each is larger than the Monte Carlo error.
#pragma once

#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>

#include "physics/bad_input.hpp"

namespace dtof::tb {

// A summary.json that cannot be compared: the message names the file (or
// directory), the key and the reason.
struct SummaryError : BadInput {
  using BadInput::BadInput;
};

// DIR/summary.json, read, parsed and checked (check_summary).
nlohmann::json load_summary(const std::string& dir);

// Throws SummaryError unless `summary` has every key compare reads, of the
// right type; `file` names it in the message.
void check_summary(const nlohmann::json& summary, const std::string& file);

// The comparison of two checked summaries, as `compare --json` prints it:
// "runs" (A, B: dir, scene file, sha256, shots, seed, level, complete),
// "scene_differences" ([{key, a, b}]), "common_random_numbers" (same seed) and
// its "note", and "figures" ([{figure, a, b, difference, z, significant}],
// difference = B - A +- sqrt(se_A^2 + se_B^2), z = |difference| / that stderr;
// null with a "reason" where a side cannot give it).
nlohmann::json compare_summaries(const nlohmann::json& a, const std::string& dir_a,
                                 const nlohmann::json& b, const std::string& dir_b);

// The comparison as the terminal shows it.
std::string compare_text(const nlohmann::json& comparison);

// |z| above this marks a difference as significant.
constexpr double kSignificantZ = 3.0;

}  // namespace dtof::tb
