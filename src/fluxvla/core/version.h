// Engine version, recorded in run directories and artifact manifests.
#pragma once

#include <string>

namespace fluxvla {

// Semantic version of the engine, e.g. "0.1.0".
const char* engine_version();
// "fluxvla 0.1.0 (RelWithDebInfo, g++ 12.2.0, C++20)"
std::string engine_version_long();

}  // namespace fluxvla
