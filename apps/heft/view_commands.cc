#include "apps/heft/view_commands.h"

#include <spawn.h>
#include <sys/wait.h>

#include <cstdio>

#include "apps/heft/commands.h"
#include "heft/cluster/stop_signal.h"
#include "heft/common/logging.h"

extern char** environ;

namespace heft::cli {

int ViewCommand(const ViewOptions& o) {
  auto log = GetLogger("view");
  const ViewerScene scene = BuildViewerScene(o, [](const std::string& name) {
    return RobotModel::Load(RobotSpecPath(name));
  });
  log->info("{}: {} ({} geoms), motion '{}', {} track(s), {} frames{}", o.source, scene.robot.name,
            scene.robot.geoms.size(), scene.motion, scene.tracks.size(), scene.tracks.front().frames,
            scene.caps.present ? ", caps " + scene.caps.source : "");
  const std::atomic<bool>& stop = cluster::InstallStopSignals();
  ServeViewer(scene, o, stop, [&](const std::string& url) {
    // Tests read this line for the port.
    std::printf("serving %s (Ctrl-C to stop)\n", url.c_str());
    std::fflush(stdout);
    if (!o.open_browser) return;
    std::string u = url;
    char prog[] = "xdg-open";
    char* argv[] = {prog, u.data(), nullptr};
    pid_t pid = 0;
    if (posix_spawnp(&pid, "xdg-open", nullptr, nullptr, argv, environ) != 0) {
      log->info("could not run xdg-open: open {} in a browser", url);
    }
  });
  log->info("stopped");
  return 0;
}

}  // namespace heft::cli
