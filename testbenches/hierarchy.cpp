#include "hierarchy.hpp"

#include <cxxabi.h>
#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cctype>
#include <cstdlib>
#include <memory>
#include <string>
#include <systemc>
#include <typeinfo>
#include <vector>

#include "pixel/modules.hpp"

namespace dtof::tb {

using namespace dtof::pixel;

namespace {

// Erases every `what` in s, and the digits after it if `with_number`.
void erase_all(std::string& s, const std::string& what, bool with_number = false) {
  for (auto at = s.find(what); at != std::string::npos; at = s.find(what, at)) {
    auto end = at + what.size();
    while (with_number && end < s.size() && std::isdigit(static_cast<unsigned char>(s[end]))) ++end;
    s.erase(at, end - at);
  }
}

// A C++ type as written, without the namespaces and SystemC's writer policy.
std::string type_text(const char* mangled) {
  int status = 0;
  std::unique_ptr<char, void (*)(void*)> d(abi::__cxa_demangle(mangled, nullptr, nullptr, &status),
                                           std::free);
  std::string s = status == 0 ? d.get() : mangled;
  erase_all(s, ", (sc_core::sc_writer_policy)", true);
  erase_all(s, ", (sc_writer_policy)", true);
  for (const char* noise : {"(anonymous namespace)::", "dtof::pixel::", "dtof::tb::", "sc_core::"})
    erase_all(s, noise);
  return s;
}

// What an interface belongs to: the object's name, or its class if it is not one.
std::string owner(const sc_core::sc_interface* i) {
  if (const auto* o = dynamic_cast<const sc_core::sc_object*>(i)) return o->name();
  return type_text(typeid(*i).name()) + " (not a module)";
}

// A multiport's interfaces: sc_port_base shows only the first, so each
// interface type the pixel binds is listed here.
template <class IF>
bool bound_as(const sc_core::sc_port_base& p, std::vector<std::string>& out) {
  const auto* b = dynamic_cast<const sc_core::sc_port_b<IF>*>(&p);
  if (!b) return false;
  for (int i = 0; i < b->size(); ++i) out.push_back(owner(b->get_interface(i)));
  return true;
}

template <class... IF>
std::vector<std::string> bindings(const sc_core::sc_port_base& p) {
  std::vector<std::string> out;
  if ((bound_as<IF>(p, out) || ...)) return out;
  if (const sc_core::sc_interface* i = p.get_interface())
    out.push_back(owner(i) + " (and others?)");
  return out;
}

std::vector<std::string> port_bindings(const sc_core::sc_port_base& p) {
  return bindings<sink_if<ShotInfo>, sink_if<ShotOver>, sink_if<SpadPhotons>, sink_if<SpadPulses>,
                  sink_if<OrOutput>, sink_if<CoincidenceOutput>, sink_if<TdcOutput>,
                  sink_if<ShotDone>, sink_if<PhotonCount>, sink_if<DetectionCount>,
                  sink_if<OrTreeCounts>, sink_if<TriggerCount>, sink_if<MeasurementDone>, shot_if,
                  sc_core::sc_signal_in_if<bool>, sc_core::sc_signal_in_if<int>,
                  sc_core::sc_signal_in_if<double>, sc_core::sc_signal_inout_if<bool>,
                  sc_core::sc_signal_inout_if<int>, sc_core::sc_signal_inout_if<double>>(p);
}

std::string joined(const std::vector<std::string>& v) {
  return v.empty() ? "(unbound)" : fmt::format("{}", fmt::join(v, ", "));
}

void describe(const sc_core::sc_object& o, int depth, std::string& out) {
  const std::string indent(static_cast<std::size_t>(2 * depth), ' ');
  const std::string kind = o.kind();
  if (const auto* p = dynamic_cast<const sc_core::sc_port_base*>(&o)) {
    out += fmt::format("{}{}: {}<{}> -> {}\n", indent, o.basename(), kind,
                       type_text(p->get_interface_type().name()), joined(port_bindings(*p)));
    return;
  }
  if (const auto* e = dynamic_cast<const sc_core::sc_export_base*>(&o)) {
    const sc_core::sc_interface* i = e->get_interface();
    out += fmt::format("{}{}: {}<{}> -> {}\n", indent, o.basename(), kind,
                       type_text(e->get_interface_type().name()), i ? owner(i) : "(unbound)");
    return;
  }
  if (dynamic_cast<const sc_core::sc_module*>(&o)) {
    out += fmt::format("{}{} ({})\n", indent, o.name(), type_text(typeid(o).name()));
    for (const sc_core::sc_object* c : o.get_child_objects()) describe(*c, depth + 1, out);
    return;
  }
  if (dynamic_cast<const sc_core::sc_prim_channel*>(&o))  // signals
    out += fmt::format("{}{}: {}\n", indent, o.basename(), type_text(typeid(o).name()));
  // Processes and the sc_vector containers (their elements are listed) are left out.
}

}  // namespace

std::string hierarchy_text() {
  std::string out;
  for (const sc_core::sc_object* o : sc_core::sc_get_top_level_objects()) describe(*o, 0, out);
  return out;
}

}  // namespace dtof::tb
