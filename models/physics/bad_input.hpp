// The base of every error that is the user's input at fault (a scene, a
// command line, an output path, a summary.json to compare): the program prints
// what() and exits 2. It lives in the lowest layer so that any layer can
// throw one.
#pragma once

#include <stdexcept>

namespace dtof {

struct BadInput : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace dtof
