# Sourced by the scripts in deploy/compose: podman settings for these
# machines (runc, explicit ulimits, netavark) through CONTAINERS_CONF.
# Nothing here is needed with Docker; docker-compose.yml holds no podman-only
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
    # The first stanza whose Suites has plain bookworm (not -security or
    # -updates only), in any .sources file; never reads stdin.
    m=$(awk 'BEGIN { RS = ""; FS = "\n" }
             { uri = ""; main = 0
               for (i = 1; i <= NF; i++) {
                 if ($i ~ /^URIs:/) { split($i, f, /[ \t]+/); uri = f[2] }
                 if ($i ~ /^Suites:/ && $i ~ /(^|[ \t])bookworm([ \t]|$)/) main = 1
               }
               if (main && uri ~ /^https?:/) { print uri; exit } }' /etc/apt/sources.list.d/*.sources </dev/null)
  fi
  if [ -z "$m" ] && [ -f /etc/apt/sources.list ]; then
    m=$(awk '$1 == "deb" && $0 ~ /bookworm/ && $0 !~ /security/ {for (i = 2; i <= NF; i++) if ($i ~ /^https?:/) {print $i; exit}}' /etc/apt/sources.list)
  fi
  [ -n "$m" ] || die "no Debian bookworm mirror in /etc/apt/sources.list*"
  printf '%s\n' "$m"
}
