// `heft motion ...`: the motion-data pipeline from mocap files to a
// validated, paired, split library.
#include "apps/heft/motion_commands.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>

#include "apps/heft/commands.h"
#include "apps/heft/progress.h"
#include "heft/common/error.h"
#include "heft/common/paths.h"
#include "heft/common/text_proto.h"
#include "heft/motion/bvh.h"
#include "heft/motion/csv_import.h"
#include "heft/motion/gmr_pickle.h"
#include "heft/motion/motion_library.h"
#include "heft/motion/npz.h"
#include "heft/motion/procedural.h"
#include "heft/motion/reconstruction.h"
#include "heft/motion/retarget.h"
#include "heft/motion/splits.h"
#include "heft/motion/vr_artifacts.h"

namespace heft::cli {
namespace {

namespace fs = std::filesystem;

std::string Extension(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

std::string Stem(const std::string& path) { return fs::path(path).stem().string(); }

MotionLibraryWriter NewWriter(const std::string& dir, const RobotModel& robot, bool overwrite) {
  return MotionLibraryWriter(dir, robot.name(), robot.joint_names(), robot.keypoint_names(), 50.0, overwrite);
}

// `config_path`, or the map in configs/retarget/ that fits the file's
// skeleton (printed).
Clip RetargetBvh(const std::string& file, const RobotModel& robot, const std::string& config_path,
                 double unit_scale, RetargetQuality* quality) {
  BvhImportOptions options;
  options.unit_scale_m = unit_scale;
  HumanMotion human = BvhToHumanMotion(LoadBvhFile(file), options);
  human.name = Stem(file);
  config::RetargetConfig rc;
  if (config_path.empty()) {
    std::string chosen;
    try {
      rc = PickRetargetConfig(human, robot.name(), SourcePath("configs/retarget"), &chosen, &robot);
    } catch (const Error& e) {
      ThrowError("{}: {}", file, e.what());
    }
    std::printf("%s: skeleton '%s' (%d joints): retarget map %s\n", file.c_str(), rc.source_skeleton().c_str(),
                human.num_joints(), chosen.c_str());
  } else {
    rc = LoadRetargetConfig(config_path);
  }
  // The retargeter reports (done, total) over its two IK passes.
  Progress progress("retarget " + human.name, 2LL * human.num_frames);
  Clip clip = Retarget(robot, human, rc, quality, [&](int done, int) { progress.Update(done); });
  clip.name = human.name;
  return clip;
}

// One robot-space clip from a file of any supported format.
Clip ImportFile(const std::string& file, const RobotModel& robot, const MotionImportOptions& o,
                std::string* source) {
  const std::string ext = Extension(file);
  if (ext == ".bvh") {
    RetargetQuality q;
    Clip clip = RetargetBvh(file, robot, o.retarget_config, o.unit_scale, &q);
    std::printf("%s: %s\n", file.c_str(), q.Summary().c_str());
    *source = "bvh:" + fs::path(file).filename().string();
    return clip;
  }
  if (ext == ".csv") {
    config::CsvImportConfig cc;
    if (!o.csv_config.empty()) cc = LoadTextProto<config::CsvImportConfig>(o.csv_config);
    if (o.csv_fps > 0) cc.set_fps(o.csv_fps);
    Clip clip = ResampleClip(robot, ImportUnitreeCsv(file, robot, cc), 50.0);
    clip.name = Stem(file);
    *source = "csv:" + fs::path(file).filename().string();
    return clip;
  }
  // A robot-space clip at its file's rate: at 50 Hz, named after the file.
  auto at_50_hz = [&](Clip clip, const char* kind) {
    if (std::abs(clip.fps - 50.0) > 1e-9) clip = ResampleClip(robot, clip, 50.0);
    clip.name = Stem(file);
    *source = std::string(kind) + ":" + fs::path(file).filename().string();
    return clip;
  };
  if (ext == ".npz") return at_50_hz(ReadNpz(file, &robot), "npz");
  if (ext == ".pkl") return at_50_hz(ReadGmrPickle(file, robot), "gmr");
  ThrowError("{}: unknown motion file type '{}' (expected .bvh, .csv, .npz or GMR's .pkl)", file, ext);
}

}  // namespace

int MotionImport(const MotionImportOptions& o) {
  if (o.files.empty()) ThrowError("motion import: give at least one file");
  auto robot = RobotModel::Load(RobotSpecPath(o.robot));
  // Every file is read before the library is opened: with --overwrite,
  // opening it removes the old one, which a bad file must not cost.
  std::vector<std::pair<Clip, std::string>> clips;
  Progress progress("import", static_cast<long long>(o.files.size()));
  for (const auto& file : o.files) {
    std::string source;
    Clip clip = ImportFile(file, *robot, o, &source);
    clips.emplace_back(std::move(clip), source);
    progress.Update(static_cast<long long>(clips.size()));
  }
  auto writer = NewWriter(o.out, *robot, o.overwrite);
  int added = 0;
  for (const auto& [clip, source] : clips) {
    writer.Add(clip, nullptr, source);
    ++added;
  }
  writer.Finish();
  std::printf("wrote %d clips to %s\n", added, o.out.c_str());
  return 0;
}

int MotionRetarget(const MotionImportOptions& o) {
  if (o.files.empty()) ThrowError("motion retarget: give at least one BVH file");
  auto robot = RobotModel::Load(RobotSpecPath(o.robot));
  // Every file is retargeted before the library is opened (--overwrite
  // removes the old one on opening; a bad file or map must not cost it).
  std::vector<std::pair<Clip, std::string>> clips;
  for (const auto& file : o.files) {
    if (Extension(file) != ".bvh") ThrowError("{}: motion retarget takes BVH files", file);
    RetargetQuality q;
    Clip clip = RetargetBvh(file, *robot, o.retarget_config, o.unit_scale, &q);
    std::printf("%s -> %s: %s\n", file.c_str(), robot->name().c_str(), q.Summary().c_str());
    clips.emplace_back(std::move(clip), "bvh:" + fs::path(file).filename().string());
  }
  auto writer = NewWriter(o.out, *robot, o.overwrite);
  for (const auto& [clip, source] : clips) writer.Add(clip, nullptr, source);
  writer.Finish();
  return 0;
}

int MotionPair(const MotionPairOptions& o) {
  auto lib = MotionLibrary::Open(o.in);
  auto robot = RobotModel::Load(RobotSpecPath(lib->robot()));
  config::VrArtifactConfig vc;
  if (!o.vr_config.empty()) vc = LoadTextProto<config::VrArtifactConfig>(o.vr_config);
  auto writer = NewWriter(o.out, *robot, o.overwrite);
  Progress progress("pair", static_cast<long long>(lib->size()));
  for (size_t i = 0; i < lib->size(); ++i) {
    const ReferenceMotion m = lib->Load(i);
    Clip raw = SimulateVrArtifacts(*robot, *m.clean, vc, o.seed + i);
    writer.Add(*m.clean, &raw, "pair:" + lib->entry(i).source, lib->entry(i).split);
    progress.Update(static_cast<long long>(i + 1));
  }
  writer.Finish();
  return 0;
}

int MotionReconstruct(const MotionReconstructOptions& o) {
  auto lib = MotionLibrary::Open(o.in);
  auto robot = RobotModel::Load(RobotSpecPath(lib->robot()));
  config::ReconstructionConfig rc = o.config.empty() ? config::ReconstructionConfig() : LoadReconstructionConfig(o.config);
  if (o.latency_frames < -1) {
    ThrowError("motion reconstruct: --latency-frames {}: expected >= 0 (or -1: the config's)", o.latency_frames);
  }
  if (o.latency_frames >= 0) rc.set_latency_frames(o.latency_frames);
  auto writer = NewWriter(o.out, *robot, o.overwrite);
  double drift_raw = 0, drift_rec = 0, mpjpe_raw = 0, mpjpe_rec = 0;
  int compared = 0, worse = 0;
  std::vector<std::string> untrusted;
  long long filled_frames = 0;
  int body_bias_clips = 0, shifted_clips = 0, weak_anchor_clips = 0;
  long long weak_anchor_frames = 0;
  Progress progress("reconstruct", static_cast<long long>(lib->size()));
  for (size_t i = 0; i < lib->size(); ++i) {
    const ReferenceMotion m = lib->Load(i);
    ReconstructionReport report;
    Clip clean = ReconstructClipWithReport(*robot, *m.raw, rc, &report);
    clean.name = m.name;
    // Clips whose drift correction failed the trust check got the
    // conservative cleanup (hold filling, smoothing, ground constraint).
    if (!report.trusted) untrusted.push_back(m.name + " (" + report.reason + ")");
    filled_frames += report.filled_frames;
    body_bias_clips += report.body_bias ? 1 : 0;
    if (report.trusted && report.weak_anchor_frames > 0) {
      weak_anchor_frames += report.weak_anchor_frames;
      ++weak_anchor_clips;
    }
    shifted_clips += report.latency_frames > 0 ? 1 : 0;
    if (m.paired()) {
      // The library's clean stream is the known truth for simulated pairs.
      const double a = FinalRootDrift(*m.raw, *m.clean), b = FinalRootDrift(clean, *m.clean);
      const double m0 = Mpjpe(*m.raw, *m.clean), m1 = Mpjpe(clean, *m.clean);
      drift_raw += a;
      drift_rec += b;
      mpjpe_raw += m0;
      mpjpe_rec += m1;
      worse += WorseThanRaw(a, b, m0, m1) ? 1 : 0;
      ++compared;
    }
    writer.Add(clean, m.paired() ? m.raw.get() : nullptr, "reconstruct:" + lib->entry(i).source, lib->entry(i).split);
    progress.Update(static_cast<long long>(i + 1));
  }
  writer.Finish();
  if (compared > 0) {
    std::printf("against the input's clean streams (%d clips): final root drift raw %.3f m -> reconstructed %.3f m; "
                "MPJPE raw %.3f m -> reconstructed %.3f m\n",
                compared, drift_raw / compared, drift_rec / compared, mpjpe_raw / compared, mpjpe_rec / compared);
    std::printf("%d of %d clips ended worse than their raw stream (drift or MPJPE)\n", worse, compared);
  }
  if (!rc.remove_drift()) std::printf("drift step off (remove_drift: false): ");
  std::printf("drift correction trusted on %zu of %zu clips", lib->size() - untrusted.size(), lib->size());
  for (size_t k = 0; k < untrusted.size(); ++k) std::printf("%s%s", k == 0 ? "; conservative cleanup for " : ", ", untrusted[k].c_str());
  std::printf("\n");
  std::printf("dropout holds: %lld frames interpolated; body bias estimated and removed on %d of %zu clips\n",
              filled_frames, body_bias_clips, lib->size());
  if (rc.remove_drift() && rc.weak_anchor_sigma_m() > 0.0) {
    std::printf("weak anchors (weak_anchor_sigma_m %g m): %lld foot-frames on %d of %zu clips (of those trusted)\n",
                rc.weak_anchor_sigma_m(), weak_anchor_frames, weak_anchor_clips, lib->size());
  }
  if (rc.latency_frames() > 0) {
    std::printf("latency: %d of %zu clips shifted %d frames earlier (latency_frames; shorter clips by less)\n",
                shifted_clips, lib->size(), rc.latency_frames());
  } else {
    std::printf("latency: not compensated (give the rig's with --latency-frames)\n");
  }
  return 0;
}

int MotionGenerate(const MotionGenerateOptions& o) {
  if (o.count < 1) ThrowError("motion generate: --count {}: expected >= 1", o.count);
  auto robot = RobotModel::Load(RobotSpecPath(o.robot));
  if (o.slow_walks && o.stratified) ThrowError("heft motion generate: --slow-walks and --stratified: give one of them");
  const auto specs = o.slow_walks ? SlowWalkSpecs(o.count, o.seed) : ProceduralSpecs(o.count, o.seed, o.stratified);
  auto writer = NewWriter(o.out, *robot, o.overwrite);
  Progress progress("generate", static_cast<long long>(specs.size()));
  for (size_t i = 0; i < specs.size(); ++i) {
    const Clip clip = GenerateMotion(*robot, specs[i]);
    writer.Add(clip, nullptr, "procedural:" + specs[i].name);
    progress.Update(static_cast<long long>(i + 1));
  }
  writer.Finish();
  std::printf("wrote %zu procedural %s clips to %s\n", specs.size(), robot->name().c_str(), o.out.c_str());
  return 0;
}

int MotionSplit(const MotionSplitOptions& o) {
  if (o.dynamic_k < 0 || o.random_n < 0) {
    ThrowError("motion split: --dynamic-k {} and --random-n {} must be >= 0", o.dynamic_k, o.random_n);
  }
  auto lib = MotionLibrary::Open(o.in);
  auto robot = RobotModel::Load(RobotSpecPath(lib->robot()));
  const int n = static_cast<int>(lib->size());
  if (o.dynamic_k + o.random_n > n) {
    ThrowError("motion split: --dynamic-k {} + --random-n {} exceeds the library's {} clips", o.dynamic_k, o.random_n, n);
  }
  std::vector<DynamicFeatures> features;
  features.reserve(n);
  Progress progress("features", n);
  for (int i = 0; i < n; ++i) {
    features.push_back(ComputeDynamicFeatures(*lib->Load(i).clean));
    progress.Update(i + 1);
  }
  config::DynamicSplitConfig dc;
  for (double w : PaperDynamicWeights()) dc.add_weights(w);
  dc.set_top_k(o.dynamic_k);
  const auto scores = DynamicScores(features, dc);
  const auto dynamic = SelectDynamic(scores, o.dynamic_k);
  const auto random = SelectRandom(n, o.random_n, o.seed, dynamic);
  std::vector<std::string> split(n, "train");
  for (int i : dynamic) split[i] = "d_dynamic";
  for (int i : random) split[i] = "d_random";
  // One library per split; held-out clips never enter train/.
  Progress write_progress("write splits", n);
  int written = 0;
  for (const char* name : {"train", "d_dynamic", "d_random"}) {
    auto writer = NewWriter((fs::path(o.out) / name).string(), *robot, o.overwrite);
    for (int i = 0; i < n; ++i) {
      if (split[i] != name) continue;
      const ReferenceMotion m = lib->Load(i);
      writer.Add(*m.clean, m.paired() ? m.raw.get() : nullptr, lib->entry(i).source, name);
      write_progress.Update(++written);
    }
    writer.Finish();
  }
  std::printf("split %d clips: d_dynamic %zu (top scores %.3f..%.3f), d_random %zu, train %zu -> %s/{train,d_dynamic,d_random}\n",
              n, dynamic.size(), dynamic.empty() ? 0.0 : scores[dynamic.front()],
              dynamic.empty() ? 0.0 : scores[dynamic.back()], random.size(), n - dynamic.size() - random.size(),
              o.out.c_str());
  return 0;
}

int MotionMerge(const MotionMergeOptions& o) {
  const MergeSummary m = MergeMotionLibraries(o.in, o.out, o.overwrite, o.split);
  std::printf("merged %zu libraries: %zu clips (%zu paired) -> %s\n", o.in.size(), m.clips, m.paired, o.out.c_str());
  return 0;
}

int MotionStats(const std::string& dir) {
  auto lib = MotionLibrary::Open(dir);
  long long frames = 0;
  int paired = 0;
  std::map<std::string, int> splits;
  for (size_t i = 0; i < lib->size(); ++i) {
    frames += lib->entry(i).num_frames;
    paired += lib->entry(i).has_raw;
    splits[lib->entry(i).split]++;
  }
  std::printf("%s: robot %s, %zu clips (%d paired), %.2f h at %.0f Hz, %zu joints, %zu bodies\n", dir.c_str(),
              lib->robot().c_str(), lib->size(), paired, frames / lib->fps() / 3600.0, lib->fps(),
              lib->joint_names().size(), lib->body_names().size());
  for (const auto& [name, count] : splits) std::printf("  split %-10s %d clips\n", name.c_str(), count);
  return 0;
}

int MotionInspect(const std::string& path, const std::string& clip_name, const std::string& robot_name) {
  const std::string ext = Extension(path);
  if (ext == ".bvh") {
    const BvhMotion bvh = LoadBvhFile(path);
    std::printf("%s: BVH, %zu joints, %d channels, %d frames at %.2f Hz\n", path.c_str(), bvh.joints.size(),
                bvh.num_channels, bvh.num_frames, 1.0 / bvh.frame_time_s);
    for (const auto& j : bvh.joints) {
      std::printf("  %-20s parent %-3d channels %zu%s\n", j.name.c_str(), j.parent, j.channels.size(),
                  j.end_site ? " (end site)" : "");
    }
    return 0;
  }
  if (ext == ".npz") {
    auto robot = RobotModel::Load(RobotSpecPath(robot_name));
    const Clip clip = ReadNpz(path, robot.get());
    std::printf("%s: npz, %d frames at %.1f Hz (%.2f s), %d joints, %d bodies\n", path.c_str(), clip.num_frames,
                clip.fps, clip.duration_s(), clip.num_joints(), clip.num_bodies());
    return 0;
  }
  auto lib = MotionLibrary::Open(path);
  if (clip_name.empty()) {
    std::printf("%s: %zu clips\n", path.c_str(), lib->size());
    for (size_t i = 0; i < lib->size(); ++i) {
      const auto& e = lib->entry(i);
      std::printf("  %-32s %6d frames %6.2f s  %-9s %s%s\n", e.name.c_str(), e.num_frames, e.num_frames / lib->fps(),
                  e.split.c_str(), e.source.c_str(), e.has_raw ? "  [raw+clean]" : "");
    }
    return 0;
  }
  const int i = lib->Find(clip_name);
  if (i < 0) ThrowError("{}: no clip named '{}'", path, clip_name);
  const ReferenceMotion m = lib->Load(i);
  const Clip& c = *m.clean;
  const auto f = ComputeDynamicFeatures(c);
  std::printf("%s: %d frames (%.2f s), paired %s\n", c.name.c_str(), c.num_frames, c.duration_s(), m.paired() ? "yes" : "no");
  std::printf("  root start (%.3f %.3f %.3f) end (%.3f %.3f %.3f)\n", c.root_pos[0], c.root_pos[1], c.root_pos[2],
              c.root_pos[3 * (c.num_frames - 1)], c.root_pos[3 * (c.num_frames - 1) + 1], c.root_pos[3 * (c.num_frames - 1) + 2]);
  std::printf("  dynamics phi: mean v_xy %.3f, max v_xy %.3f, v95 %.3f, a95 %.3f, dz %.3f, max v_z %.3f, yaw rms %.3f, "
              "yaw95 %.3f, qd rms %.3f, qd95 %.3f, qdd rms %.3f, qdd95 %.3f\n",
              f[0], f[1], f[2], f[3], f[4], f[5], f[6], f[7], f[8], f[9], f[10], f[11]);
  return 0;
}

int MotionExport(const std::string& dir, const std::string& clip_name, const std::string& out) {
  auto lib = MotionLibrary::Open(dir);
  const int i = lib->Find(clip_name);
  if (i < 0) ThrowError("{}: no clip named '{}'", dir, clip_name);
  // Body 0 of the npz is the root, named after the robot's root body.
  auto robot = RobotModel::Load(RobotSpecPath(lib->robot()));
  WriteNpz(out, *lib->Load(i).clean, robot->spec().root_body());
  std::printf("wrote %s\n", out.c_str());
  return 0;
}

}  // namespace heft::cli
