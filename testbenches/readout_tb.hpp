// The readout of a run: each finished measurement goes through the estimators
// (models/readout), the distances are assessed against the scene's truth, and
// with a target relative error the run stops once every estimator's figure has
// reached it.
#pragma once

#include <fstream>
#include <optional>
#include <string>
#include <vector>

#include "pixel/modules.hpp"
#include "readout/assessment.hpp"
#include "readout/readout.hpp"
#include "scene/scene.hpp"

namespace dtof::tb {

struct ConvergenceTarget {
  double rel_error = 0;                // 0: run every measurement of the scene
  std::string figure = "precision_m";  // a name of readout::figures()
  // Below this many measurements a spread is too uncertain to judge its error.
  static constexpr std::uint64_t kMinMeasurements = 20;
};

struct EstimatorResult {
  std::string name;
  readout::Assessment assessment;
};

// Where the per-measurement tables go, row by row as the run goes (empty: nowhere).
struct ReadoutFiles {
  std::string measurements_csv;  // one row per measurement: its shots and each estimator's distance
  std::string convergence_csv;   // with a target: each check of the target figure
};

// Memory does not grow with the measurements (but for the blind method's bins,
// readout::Assessor): rows go to the files as they come.
class ReadoutRunner {
 public:
  ReadoutRunner(const scene::Scene& scene, double laser_sigma_s, double jitter_sigma_s,
                double lsb_s, double delay_s, ConvergenceTarget target, const ReadoutFiles& files);
  void add(const pixel::MeasurementDone& m, std::uint64_t shots_so_far, double runtime_s);
  bool converged() const { return converged_; }
  bool needs_times() const;  // the histogram-less estimator is among them
  std::vector<EstimatorResult> results() const;
  // The bound of the precision for the run's histogram (readout::precision_bound),
  // the echo at the time of flight plus the delay the runner calibrates out.
  readout::PrecisionBound precision_bound(const std::vector<std::uint64_t>& total,
                                          std::uint64_t measurements, double tof_s) const {
    return readout::precision_bound(total, measurements, lsb_s_, tof_s + delay_s_,
                                    config_.estimator);
  }
  void close();  // flushes the files; throws if a write failed

 private:
  readout::ReadoutConfig config_;
  readout::AssessmentConfig assessment_;
  readout::Estimator estimator_;
  std::vector<readout::Estimator> estimators_;
  double lsb_s_, delay_s_;
  ConvergenceTarget target_;
  std::vector<readout::Assessor> assessors_;  // one per estimator
  std::uint64_t next_blind_check_ = 0;  // the target is the blind fraction: when to look again
  ReadoutFiles paths_;
  std::ofstream measurements_, convergence_;
  bool converged_ = false;
};

}  // namespace dtof::tb
