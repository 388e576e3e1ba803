#!/usr/bin/env bash
# A Python 3.11 base image made from Debian's archive alone, for a machine that
# cannot pull python:3.11-slim from Docker Hub: debootstrap bookworm (minbase,
# plus python3 and python3-venv; bookworm's python3 is 3.11), then the engine
# imports the root file system as an image. docker/Dockerfile builds on it with
#   --build-arg BASE=localhost/swarm-sitl-base
#
#   docker/debian-base.sh [--engine podman|docker] [--tag NAME] [--mirror URL] [--rebuild]
#
# An image of that name already present is kept (the engine is the cache), unless
# --rebuild. Needs root (debootstrap) and the `debootstrap` package.
set -euo pipefail

engine=""
tag="localhost/swarm-sitl-base"
mirror="http://deb.debian.org/debian"
rebuild=0
while [ $# -gt 0 ]; do
  case "$1" in
    --engine) engine="$2"; shift 2 ;;
    --tag) tag="$2"; shift 2 ;;
    --mirror) mirror="$2"; shift 2 ;;
    --rebuild) rebuild=1; shift ;;
    -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
    *) echo "debian-base.sh: unknown argument $1" >&2; exit 2 ;;
  esac
done
# shellcheck source=docker/engine.sh
. "$(dirname "$0")/engine.sh"
swarm_engine "$engine"
engine="$ENGINE"

if [ "$rebuild" = 0 ] && "$engine" image inspect "$tag" >/dev/null 2>&1; then
  echo "debian-base.sh: $tag is already there (--rebuild to make it again)"
  exit 0
fi
if [ "$(id -u)" != 0 ]; then
  echo "debian-base.sh: debootstrap needs root" >&2; exit 1
fi
command -v debootstrap >/dev/null 2>&1 || {
  echo "debian-base.sh: debootstrap is missing (apt-get install debootstrap)" >&2; exit 1; }

root=$(mktemp -d /var/tmp/swarm-sitl-base.XXXXXX)
trap 'rm -rf "$root"' EXIT
t0=$(date +%s)
echo "debian-base.sh: debootstrap bookworm from $mirror into $root"
debootstrap --variant=minbase --include=python3,python3-venv,ca-certificates \
  bookworm "$root" "$mirror" >"$root.log" 2>&1 || {
  tail -n 30 "$root.log" >&2; rm -f "$root.log"; exit 1; }
rm -f "$root.log"
# what an image does not need: downloaded packages, package lists, docs
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/* \
  "$root"/usr/share/doc/* "$root"/usr/share/man/* "$root"/usr/share/locale/*
t1=$(date +%s)
tar -C "$root" --numeric-owner -c . | "$engine" import \
  --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
  --change 'ENV LANG=C.UTF-8' \
  --change 'CMD ["python3"]' \
  - "$tag" >/dev/null 2>"$root.log" || { cat "$root.log" >&2; rm -f "$root.log"; exit 1; }
rm -f "$root.log"
t2=$(date +%s)
"$engine" run --rm "$tag" python3 -c 'import sys, venv; assert sys.version_info[:2] >= (3, 11), sys.version'
echo "debian-base.sh: $tag made (debootstrap $((t1 - t0)) s, import $((t2 - t1)) s)"
