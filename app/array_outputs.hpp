// What an array run writes into --out DIR (docs/outputs.md, docs/arrays.md):
// only the outputs array.outputs asks for, and summary.json.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "array.hpp"
#include "report.hpp"

namespace dtof::tb {

// The file names the scene asks for, summary.json last.
std::vector<std::string> array_output_names(const scene::Scene& scene);
// Every file an array run may write, whatever its scene asks.
std::vector<std::string> array_output_names();
// The content of one of them.
std::string array_output(const std::string& name, const scene::Scene& scene,
                         const ArrayResult& result, const Provenance& provenance);

// The estimator whose distances make the depth image and the point cloud:
// readout.estimator, or matched_filter when it is "all".
std::string depth_estimator(const scene::Scene& scene);
// A pixel's measured range by that estimator; nullopt where it detected nothing.
std::optional<double> measured_range_m(const scene::Scene& scene, const PixelResult& pixel);

// array.mode = altimeter: histogram.csv and summary.json of the channel, as a
// single run writes them, with "altimeter" (its pixels, its true distance).
std::string altimeter_output(const std::string& name, const ChannelResult& channel,
                             const Provenance& provenance);

nlohmann::json array_summary_json(const scene::Scene& scene, const ArrayResult& result,
                                  const Provenance& provenance);
std::string array_summary_text(const scene::Scene& scene, const ArrayResult& result);

// A rows x columns 16-bit greyscale PNG (row 0 at the top), with tEXt chunks.
std::string png_gray16(int rows, int columns, const std::vector<std::uint16_t>& pixels,
                       const std::vector<std::pair<std::string, std::string>>& text);

}  // namespace dtof::tb
