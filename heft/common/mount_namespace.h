// A mount namespace of the process's own, for tests and soaks that mount a
// small tmpfs (a full disk on demand) without the mount outliving them or
// showing outside: they re-execute themselves through `unshare -m
// --propagation private` (needs root), and the kernel drops their mounts
// with the namespace when the process exits.
#pragma once

#include <cstdint>
#include <string>

namespace heft {

// Whether this process runs in a mount namespace made for it by
// ReexecInOwnMountNamespace: the environment records this process's pid
// and the namespace it was re-executed from, and ours is another. (Its
// children inherit the record, not the pid: for them it is false.)
bool InOwnMountNamespace();

// Unless InOwnMountNamespace(): records this mount namespace in the
// environment and re-executes this binary (argv) under `unshare -m
// --propagation private`; it returns only if that is not possible, with
// the reason in *why (empty when already inside one).
void ReexecInOwnMountNamespace(int argc, char** argv, std::string* why);

// Mounts a tmpfs of `size_bytes` on the directory `path` (created), or
// throws heft::Error naming the path and the errno text. Refuses outside a
// mount namespace of the process's own (InOwnMountNamespace), so the mount
// cannot leak into the machine's.
void MountTmpfs(const std::string& path, uint64_t size_bytes);

// Detaches the mount on `path` (MNT_DETACH); throws heft::Error with the
// errno text.
void Unmount(const std::string& path);

}  // namespace heft
