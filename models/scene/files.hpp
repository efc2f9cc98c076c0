// Reading the files a scene names: the scene itself and its data tables (laser
// envelope, TDC DNL/INL, solar spectrum), all through one bounded reader and
// one CSV reader. Internal to the scene layer.
#pragma once

#include <cstddef>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

#include "scene/scene.hpp"

namespace dtof::scene::detail {

// Paths are escaped but not cut (4096 is PATH_MAX on Linux).
std::string quoted_path(const std::filesystem::path& p);

// Empty if the file can be read, else why not.
std::string unreadable(const std::filesystem::path& p);

// The file's text into `text`, at most 64 MiB; empty, or why not.
std::string read_bounded(const std::filesystem::path& p, std::string& text);

// One numeric row of a CSV: returns "" or why the row is wrong.
using CsvRow = std::function<std::string(int line, const std::vector<double>& values)>;

// Numeric CSV rows of `columns` fields: '#' comments and blank lines skipped,
// up to `header_lines` non-numeric lines first. Calls row(line, values). Errors
// are SceneErrors naming the file, the line and `key` (the key naming the file).
void read_csv(const std::string& file, const char* key, std::size_t columns, const char* what,
              int header_lines, const CsvRow& row);

// An array's depth and reflectivity maps (scene/maps.cpp), into scene.target.
void read_maps(Scene& scene);

// Reads every data file the scene names into it (Pulse samples, Tdc tables,
// Background spectrum) and checks what each file alone must satisfy.
void read_data_files(Scene& scene);

}  // namespace dtof::scene::detail
