# Sourced by the scripts in deploy/compose: podman settings for these
# machines (runc, explicit ulimits, netavark) through CONTAINERS_CONF.
# Nothing here is needed with Docker; compose.yaml holds no podman-only
# setting.
compose_dir="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo_root="$(cd "$compose_dir/../.." && pwd)"
export CONTAINERS_CONF="${CONTAINERS_CONF:-$compose_dir/containers.conf}"
HEFT_BASE_IMAGE="${HEFT_BASE_IMAGE:-localhost/debian:12}"
HEFT_IMAGE="${HEFT_IMAGE:-localhost/heft:latest}"

log() { printf '%s: %s\n' "$(basename "$0")" "$*" >&2; }
die() { log "error: $*"; exit 1; }

# The Debian mirror apt already uses (deb822 .sources or one-line lists).
debian_mirror() {
  local m=""
  if compgen -G "/etc/apt/sources.list.d/*.sources" >/dev/null; then
    m=$(awk '/^URIs:/ {print $2; exit}' $(grep -l -i 'bookworm' /etc/apt/sources.list.d/*.sources | head -1) 2>/dev/null || true)
  fi
  if [ -z "$m" ] && [ -f /etc/apt/sources.list ]; then
    m=$(awk '$1 == "deb" && $0 ~ /bookworm/ && $0 !~ /security/ {for (i = 2; i <= NF; i++) if ($i ~ /^https?:/) {print $i; exit}}' /etc/apt/sources.list)
  fi
  [ -n "$m" ] || die "no Debian bookworm mirror in /etc/apt/sources.list*"
  printf '%s\n' "$m"
}
