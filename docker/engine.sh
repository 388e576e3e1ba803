# shellcheck shell=bash
# Sourced by docker/fly.sh and docker/debian-base.sh: pick the container engine
# and its compose tool, and settle podman's two host-specific needs.
#
#   swarm_engine [podman|docker]   sets ENGINE; for podman also exports CONTAINERS_CONF
#   swarm_compose                  sets the array COMPOSE (docker compose / podman-compose)
#
# podman: a containers.conf of our own (CONTAINERS_CONF) that
# - asks for runc where it is installed: crun (podman's default when both are
#   there) refuses hosts with hybrid cgroups (v1 controllers beside a v2 mount);
# - gives every container explicit file and process limits: podman otherwise asks
#   the runtime to raise them (nofile to 1048576), which a host that caps its own
#   limits (a sandbox, a CI runner) refuses with "error setting rlimit".
# SWARM_CONTAINERS_CONF=keep leaves the user's own podman configuration alone.

# shellcheck disable=SC2034  # COMPOSE is the caller's
COMPOSE=()

swarm_engine() {
  ENGINE="${1:-${SWARM_ENGINE:-}}"
  if [ -z "$ENGINE" ]; then
    if command -v podman >/dev/null 2>&1; then ENGINE=podman
    elif command -v docker >/dev/null 2>&1; then ENGINE=docker
    else
      echo "neither podman nor docker is installed" >&2
      return 1
    fi
  fi
  command -v "$ENGINE" >/dev/null 2>&1 || { echo "$ENGINE is not installed" >&2; return 1; }
  if [ "$ENGINE" = podman ] && [ "${SWARM_CONTAINERS_CONF:-}" != keep ]; then
    local conf
    conf="${TMPDIR:-/tmp}/swarm-sitl-containers-$(id -u).conf"
    {
      echo "[containers]"
      echo 'default_ulimits = ["nofile=4096:4096", "nproc=4096:4096"]'
      if command -v runc >/dev/null 2>&1; then
        echo "[engine]"
        echo 'runtime = "runc"'
      fi
    } >"$conf.$$"
    mv -f "$conf.$$" "$conf"
    export CONTAINERS_CONF="$conf"
  fi
  export ENGINE
}

swarm_compose() {
  if [ "$ENGINE" = docker ]; then
    if docker compose version >/dev/null 2>&1; then COMPOSE=(docker compose)
    elif command -v docker-compose >/dev/null 2>&1; then COMPOSE=(docker-compose)
    else
      echo "docker has no compose plugin (docker compose) and docker-compose is missing" >&2
      return 1
    fi
    return 0
  fi
  command -v podman-compose >/dev/null 2>&1 || {
    echo "podman-compose is missing: pip install 'podman-compose>=1.1'" >&2
    return 1
  }
  # podman-compose before 1.1 (Debian 12 packages 1.0.3) ignores a network's
  # ipam block and the services' ipv4_address: the CLI's fixed addresses would
  # not be the containers' own
  local version
  version=$(podman-compose version 2>/dev/null | sed -n 's/^podman-composer* version:* *\([0-9][0-9.]*\).*/\1/p' | head -n 1)
  if [ -z "$version" ] || [ "$(printf '%s\n' 1.1 "$version" | sort -V | head -n 1)" != 1.1 ]; then
    echo "podman-compose ${version:-(unknown version)} ignores fixed addresses (ipam, ipv4_address); pip install 'podman-compose>=1.1'" >&2
    return 1
  fi
  COMPOSE=(podman-compose)
}
