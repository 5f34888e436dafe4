#include "heft/rl/shipped_manifest.h"

#include <filesystem>
#include <set>

#include "heft/common/checksum.h"
#include "heft/common/error.h"
#include "heft/common/text_proto.h"

namespace heft {

namespace fs = std::filesystem;

config::ShippedManifest LoadShippedManifest(const std::string& path) {
  const auto m = LoadTextProto<config::ShippedManifest>(path);
  std::set<std::string> seen;
  for (int i = 0; i < m.files_size(); ++i) {
    const auto& f = m.files(i);
    if (!f.has_path() || f.path().empty() || !f.has_size() || !f.has_crc64()) {
      ThrowError("{}: field files[{}]: needs path, size and crc64", path, i);
    }
    const fs::path rel = fs::path(f.path()).lexically_normal();
    if (rel.is_absolute() || rel.has_parent_path()) {
      ThrowError("{}: field files[{}].path: '{}' must name a file beside the manifest", path, i, f.path());
    }
    if (!seen.insert(rel.string()).second) {
      ThrowError("{}: field files[{}].path: '{}' is listed twice", path, i, f.path());
    }
  }
  return m;
}

void CheckShippedFile(const std::string& path, const std::string& bytes) {
  // A link into a policies directory is checked against that directory's manifest.
  std::error_code ec;
  fs::path file = fs::weakly_canonical(fs::path(path), ec);
  if (ec) file = fs::path(path);
  const fs::path manifest_path = file.parent_path() / kShippedManifestName;
  if (!fs::exists(manifest_path, ec)) return;
  const config::ShippedManifest m = LoadShippedManifest(manifest_path.string());
  const std::string name = file.filename().string();
  for (const auto& f : m.files()) {
    if (fs::path(f.path()).lexically_normal().string() != name) continue;
    CheckShippedEntry(f, path, bytes, manifest_path.string());
    return;
  }
}

void CheckShippedEntry(const config::ShippedManifest::File& entry, const std::string& path, const std::string& bytes,
                       const std::string& manifest_path) {
  const uint64_t crc = Crc64(bytes);
  if (static_cast<int64_t>(bytes.size()) != entry.size() || crc != entry.crc64()) {
    ThrowError("{}: {} bytes, CRC-64 {}; {} records {} bytes, CRC-64 {}: the file is not the one "
               "shipped (restore it with git, or record the new file in the manifest)",
               path, bytes.size(), crc, manifest_path, entry.size(), entry.crc64());
  }
}

}  // namespace heft
