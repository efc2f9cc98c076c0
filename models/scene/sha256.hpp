// SHA-256 (FIPS 180-4) of a byte string, as 64 lower-case hex digits: the scene
// file's fingerprint in summary.json. Small and self-contained, so the project
// needs no crypto library for it.
#pragma once

#include <string>
#include <string_view>

namespace dtof::scene {

std::string sha256_hex(std::string_view bytes);

}  // namespace dtof::scene
