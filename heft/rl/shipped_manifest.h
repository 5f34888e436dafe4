// The manifest of heft's shipped policies (models/<robot>/policies/
// manifest.textproto, proto/heft/shipped.proto): which files are shipped,
// their sizes and CRC-32s, and how they were made. Every checkpoint or
// exported policy heft reads (ReadCheckpoint) is checked against the
// manifest beside it, if there is one and it lists the file: a shipped file
// that was changed or truncated is refused, naming the file.
#pragma once

#include <string>

#include "heft/shipped.pb.h"

namespace heft {

// The manifest's file name in a policies directory.
inline constexpr char kShippedManifestName[] = "manifest.textproto";

// Parses a manifest. Throws heft::Error naming the file and field on a
// parse error, a file entry without path, size or crc32, or a path listed
// twice.
config::ShippedManifest LoadShippedManifest(const std::string& path);

// If `path`'s directory holds a manifest that lists `path` (by its name
// relative to that directory), checks `bytes` (the file's content) against
// the recorded size and CRC-32. Throws heft::Error naming the file, both
// sizes and both CRCs on a mismatch, and the manifest if it is invalid.
// Files the manifest does not list, and directories without one, pass.
void CheckShippedFile(const std::string& path, const std::string& bytes);

// Checks `bytes` (the content of `path`) against one entry of the manifest
// at `manifest_path`; throws as CheckShippedFile does.
void CheckShippedEntry(const config::ShippedManifest::File& entry, const std::string& path, const std::string& bytes,
                       const std::string& manifest_path);

}  // namespace heft
