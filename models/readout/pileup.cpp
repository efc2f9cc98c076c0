#include "readout/pileup.hpp"

#include <cmath>
#include <stdexcept>

namespace dtof::readout {

Histogram coates_correct(const Histogram& h, std::uint64_t shots) {
  Histogram out{{}, h.lsb_s};
  const auto n_shots = static_cast<double>(shots);
  double total = 0;
  for (double n : h.counts) total += n;
  if (total > n_shots) throw std::invalid_argument("coates_correct: histogram counts exceed shots");
  double remaining = n_shots;  // D_k: shots not stopped before bin k
  for (double n : h.counts) {
    if (remaining <= 0) break;  // no shot left to see this bin or any later one
    // n = D (every remaining shot stopped here) has an unbounded maximum-likelihood
    // intensity; half a count fewer keeps it finite and growing with D.
    const double p = n < remaining ? n / remaining : 1.0 - 0.5 / remaining;
    out.counts.push_back(-n_shots * std::log1p(-p));
    remaining -= n;
  }
  return out;
}

}  // namespace dtof::readout
