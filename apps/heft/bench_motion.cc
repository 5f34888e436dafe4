// `heft bench motion`: retargeting frames/s on one core (CMU 131_01 to the
// robot), and the load time of a generated library of >= 10,000 clips
// (index open, then every clip read, checksummed, decompressed, validated).
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "apps/heft/commands.h"
#include "apps/heft/motion_commands.h"
#include "apps/heft/progress.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/motion/bvh.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/procedural.h"
#include "heft/motion/retarget.h"

namespace heft::cli {
namespace {

using Clock = std::chrono::steady_clock;
double Since(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

}  // namespace

int BenchMotion(const BenchMotionOptions& o) {
  if (o.clips < 10000) ThrowError("--clips {}: expected >= 10000 (the issue's library size floor)", o.clips);
  auto robot = RobotModel::Load(RobotSpecPath(o.robot));

  // Retargeting, single core.
  const std::string bvh = o.bvh.empty() ? SourceDir() + "/data/mocap/cmu/131_01.bvh" : o.bvh;
  if (!o.bvh.empty() && !std::filesystem::exists(bvh)) ThrowError("--bvh {}: no such file", bvh);
  double retarget_fps = -1, keypoint_error = -1;
  if (std::filesystem::exists(bvh)) {
    const HumanMotion human = BvhToHumanMotion(LoadBvhFile(bvh), BvhImportOptions{});
    const auto rc = LoadRetargetConfig(SourcePath("configs/retarget/cmu_to_" + robot->name() + ".textproto"));
    RetargetQuality q;
    const auto t = Clock::now();
    Retarget(*robot, human, rc, &q);
    retarget_fps = human.num_frames / Since(t);
    keypoint_error = q.mean_keypoint_error_m;
    std::printf("retarget 131_01.bvh -> %s: %d frames, %.0f frames/s on one core; %s\n", robot->name().c_str(),
                human.num_frames, retarget_fps, q.Summary().c_str());
  } else {
    std::printf("retarget: %s absent, skipped (give a CMU-skeleton BVH with --bvh)\n", bvh.c_str());
  }

  // A generated library: 100 distinct procedural clips, written round-robin
  // under unique names until it holds o.clips clips.
  namespace fs = std::filesystem;
  const std::string dir = o.dir.empty() ? (fs::temp_directory_path() / "heft_bench_motion_lib").string() : o.dir;
  const int unique = std::min(100, o.clips);
  std::vector<Clip> clips;
  auto specs = ProceduralSpecs(unique, 7);
  // 8 s clips: the paper's SEED library averages 7.85 s (134.35 h / 61,612).
  for (auto& s : specs) s.duration_s = 8.0;
  auto t = Clock::now();
  for (const auto& s : specs) clips.push_back(GenerateMotion(*robot, s));
  const double generate_s = Since(t);
  t = Clock::now();
  {
    MotionLibraryWriter writer(dir, robot->name(), robot->joint_names(), robot->keypoint_names(), 50.0, true);
    Progress progress("write", o.clips);
    for (int i = 0; i < o.clips; ++i) {
      Clip c = clips[i % unique];
      c.name = c.name + "_" + std::to_string(i);
      writer.Add(c, nullptr, "bench");
      progress.Update(i + 1);
    }
    writer.Finish();
  }
  const double write_s = Since(t);
  double bytes = 0;
  for (const auto& e : fs::directory_iterator(dir)) bytes += static_cast<double>(fs::file_size(e.path()));

  // Note: the shards were just written, so the page cache is warm.
  t = Clock::now();
  auto lib = MotionLibrary::Open(dir);
  const double open_s = Since(t);
  t = Clock::now();
  long long frames = 0;
  for (size_t i = 0; i < lib->size(); ++i) frames += lib->Load(i).clean->num_frames;
  const double load_s = Since(t);
  std::printf("library: %zu clips (%lld frames, %.0f MB) generated %.2f s (100 unique), written %.1f s; "
              "open (index only) %.1f ms; load all clips %.2f s (%.0f us/clip)\n",
              lib->size(), frames, bytes / 1e6, generate_s, write_s, open_s * 1e3, load_s, load_s / lib->size() * 1e6);
  if (o.dir.empty()) fs::remove_all(dir);
  std::printf("robot=%s retarget_frames_per_s=%.0f retarget_keypoint_error_m=%.4f library_clips=%zu library_mb=%.0f "
              "open_ms=%.1f load_all_s=%.2f load_us_per_clip=%.0f\n",
              robot->name().c_str(), retarget_fps, keypoint_error, lib->size(), bytes / 1e6, open_s * 1e3, load_s,
              load_s / lib->size() * 1e6);
  return 0;
}

}  // namespace heft::cli
