// Warnings about setups that cannot work: each is printed to stderr once, when
// it is found (the static ones before the simulation starts), and listed in
// summary.json under "warnings". The checks live here, in one place.
#pragma once

#include <string>
#include <vector>

#include "physics/budget.hpp"
#include "physics/envelope.hpp"
#include "pixel/coincidence.hpp"
#include "pixel/or_tree.hpp"
#include "scene/scene.hpp"

namespace dtof::tb {

struct Warning {
  std::string code;  // short id, e.g. "echo_beyond_tdc_range"
  std::string message;
};

class Warnings {
 public:
  explicit Warnings(bool print = true) : print_(print) {}  // false: a worker of `run -j`
  // Prints "dtofsim: warning: MESSAGE" to stderr unless this warning was given already.
  void add(const std::string& code, const std::string& message);
  const std::vector<Warning>& list() const { return list_; }

 private:
  bool print_;
  std::vector<Warning> list_;
};

// What the static checks need: the blocks' configurations as the run uses them.
struct SetupFacts {
  double tof_s = 0;
  const phys::Envelope* envelope = nullptr;
  pixel::OrTreeConfig or_tree;
  pixel::CoincidenceConfig coincidence;  // photons = 1: no coincidence block
  double tdc_range_s = 0;
};

// The part of the echo the TDC must see: its centre to the envelope's 3-sigma
// point (the 99.865 % quantile; +3 sigma for a Gaussian pulse).
double echo_end_s(const SetupFacts& f);

// Known before the simulation: the echo beyond the TDC range, a coincidence that
// can never fire, scene sections left out (their defaults named).
void check_setup(const scene::Scene& scene, const SetupFacts& facts, Warnings& w);

// Known after it: a run that ended without a single trigger.
void check_triggers(std::uint64_t shots, std::uint64_t triggers, Warnings& w);

}  // namespace dtof::tb
