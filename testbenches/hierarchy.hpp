// The elaborated SystemC hierarchy as text (`dtofsim elaborate`): every module
// with its C++ class, its ports and exports with their interface and what each
// is bound to, and its signals. Call it once the elaboration is complete.
#pragma once

#include <string>

namespace dtof::tb {

std::string hierarchy_text();

}  // namespace dtof::tb
