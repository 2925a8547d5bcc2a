#pragma once

#include <string>

#include <spdlog/spdlog.h>

namespace densesfm {

// Sets spdlog's global level from "trace|debug|info|warn|error|off"; throws
// Error for other names.
void SetLogLevel(const std::string& level);

}  // namespace densesfm
