#pragma once

#include <map>
#include <string>

namespace ards {

// Versions of the libraries this core was built against, for `ards doctor`.
std::map<std::string, std::string> build_info();

}  // namespace ards
