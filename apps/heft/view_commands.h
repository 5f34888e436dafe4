// `heft view RUN_OR_CLIP`: thin wiring of heft/view.
#pragma once

#include "heft/view/viewer.h"

namespace heft::cli {

// Builds the scene, serves it on 127.0.0.1 until SIGINT/SIGTERM, prints the
// URL (and opens it with xdg-open unless options.open_browser is false).
int ViewCommand(const ViewOptions& options);

}  // namespace heft::cli
