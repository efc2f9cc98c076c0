// Pile-up correction of a first-event histogram (Coates 1968).
#pragma once

#include <cstdint>

#include "readout/estimators.hpp"

namespace dtof::readout {

// counts: first-event histogram of `shots` shots (shots without a stop included in
// `shots`, not in the counts). Returns the expected counts per bin without
// pile-up, shots * -log(1 - p_k), with p_k = n_k / (shots - sum_{j<k} n_j).
// Bins after the last stop (no shot left to detect in them) carry no information
// and are dropped: the result may be shorter than the input. A bin that stopped
// every remaining shot (p_k = 1, unbounded intensity) uses p_k = 1 - 1/(2 D_k).
// Throws std::invalid_argument if the counts exceed `shots`.
Histogram coates_correct(const Histogram& counts, std::uint64_t shots);

}  // namespace dtof::readout
