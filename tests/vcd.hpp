// A small VCD reader for tests: the value changes of a dtofsim VCD with full
// signal names, and its comments.
#pragma once

#include <map>
#include <sstream>
#include <string>
#include <vector>

struct VcdChange {
  long long t_fs;
  std::string name;   // e.g. "pixel.tdc.code"
  std::string value;  // "0", "1", or an integer's "b1010" / "bx"
  bool operator==(const VcdChange& o) const {
    return t_fs == o.t_fs && name == o.name && value == o.value;
  }
};

struct Vcd {
  std::vector<std::string> names;  // declared, in order
  std::vector<VcdChange> changes;  // in file order
  std::vector<std::string> comments;
  long long end_fs = 0;  // the last timestamp
};

inline Vcd parse_vcd(const std::string& text) {
  Vcd v;
  std::map<std::string, std::string> ids;
  std::vector<std::string> scope;
  std::istringstream in(text);
  std::string tok;
  long long t = 0;
  while (in >> tok) {
    if (tok == "$comment" || tok == "$date" || tok == "$version") {
      std::string c, word;
      while (in >> word && word != "$end") c += (c.empty() ? "" : " ") + word;
      if (tok == "$comment") v.comments.push_back(c);
    } else if (tok == "$scope") {
      std::string kind, name, end;
      in >> kind >> name >> end;
      scope.push_back(name);
    } else if (tok == "$upscope") {
      in >> tok;
      scope.pop_back();
    } else if (tok == "$var") {
      std::string type, width, id, ref, end;
      in >> type >> width >> id >> ref >> end;
      std::string full;
      for (const auto& s : scope) full += s + ".";
      ids[id] = full + ref;
      v.names.push_back(full + ref);
    } else if (tok == "$timescale" || tok == "$enddefinitions") {
      while (in >> tok && tok != "$end") {
      }
    } else if (tok[0] == '#') {
      t = v.end_fs = std::stoll(tok.substr(1));
    } else if (tok[0] == 'b') {
      std::string id;
      in >> id;
      v.changes.push_back({t, ids.at(id), tok});
    } else if (tok[0] == '0' || tok[0] == '1') {
      v.changes.push_back({t, ids.at(tok.substr(1)), tok.substr(0, 1)});
    }
  }
  return v;
}

// An integer value ("b101" -> 5, 32-bit two's complement); "bx" -> missing.
inline bool vcd_integer(const std::string& value, long long* out) {
  if (value.size() < 2 || value[0] != 'b' || value[1] == 'x') return false;
  const unsigned long long u = std::stoull(value.substr(1), nullptr, 2);
  *out = u >= (1ull << 31) ? static_cast<long long>(u) - (1ll << 32) : static_cast<long long>(u);
  return true;
}
