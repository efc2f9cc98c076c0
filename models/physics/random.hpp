// Counter-based random streams. Every stream is keyed by a hash of
// (run seed, pixel, SPAD, shot, purpose[, slot]) so a draw never depends on the
// order in which blocks, shots or processes run.
#pragma once

#include <cstdint>
#include <initializer_list>

namespace dtof::rng {

// What a stream is for; part of its key so two purposes never share draws.
enum class Purpose : std::uint64_t {
  background = 1,
  echo,
  dark,
  spad_state,
  tdc_jitter,
  photon_count
};

inline std::uint64_t splitmix64(std::uint64_t& x) {
  std::uint64_t z = (x += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

// Order-sensitive hash of a list of words.
std::uint64_t hash_words(std::initializer_list<std::uint64_t> words);

struct StreamKey {
  std::uint64_t seed = 0, pixel = 0, spad = 0, shot = 0;
  Purpose purpose = Purpose::background;
  std::uint64_t hash(std::uint64_t sub = 0) const {
    return hash_words({seed, pixel, spad, shot, static_cast<std::uint64_t>(purpose), sub});
  }
};

// xoshiro256** seeded from one 64-bit key.
class Rng {
 public:
  explicit Rng(std::uint64_t key);
  std::uint64_t next();
  double uniform();      // in (0, 1]: safe for -log(U)
  double exponential();  // unit mean
  double normal();       // standard normal
  std::uint64_t poisson(double mean);

 private:
  std::uint64_t s_[4];
};

}  // namespace dtof::rng
