// The readout of a run: each finished measurement goes through the estimators
// (models/readout), the distances are assessed against the scene's truth, and
// with a target relative error the run stops once every estimator's figure has
// reached it.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include "pixel/modules.hpp"
#include "readout/assessment.hpp"
#include "readout/readout.hpp"
#include "scene/scene.hpp"

namespace dtof::tb {

struct ConvergenceTarget {
  double rel_error = 0;              // 0: run every measurement of the scene
  std::string figure = "precision_m";
  // Below this many measurements a spread is too uncertain to judge its error.
  static constexpr std::uint64_t kMinMeasurements = 20;
};

// The figure names of summary.json, as readout::relative_stderr names them.
const std::vector<std::pair<std::string, std::string>>& figure_names();

struct EstimatorResult {
  std::string name;
  readout::Assessment assessment;
};

class ReadoutRunner {
 public:
  ReadoutRunner(const scene::Scene& scene, double laser_sigma_s, double jitter_sigma_s,
                double lsb_s, double latency_s, ConvergenceTarget target);
  void add(const pixel::MeasurementDone& m, std::uint64_t shots_so_far, double runtime_s);
  bool converged() const { return converged_; }
  bool needs_times() const;  // the histogram-less estimator is among them
  std::vector<EstimatorResult> results() const;
  std::string measurements_csv() const;
  const std::string& convergence_csv() const { return convergence_csv_; }

 private:
  readout::ReadoutConfig config_;
  readout::AssessmentConfig assessment_;
  readout::Estimator estimator_;
  std::vector<readout::Estimator> estimators_;
  double lsb_s_;
  ConvergenceTarget target_;
  std::vector<std::uint64_t> shots_;                         // per measurement
  std::vector<std::vector<std::optional<double>>> distances_;  // [estimator][measurement]
  std::string convergence_csv_ = "shots,runtime_s,estimator,value,stderr\n";
  bool converged_ = false;
};

}  // namespace dtof::tb
