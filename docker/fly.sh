#!/usr/bin/env bash
# Build the image and fly docker/compose.yaml for real, with Docker or podman,
# then check what came out. Two flights, one after the other:
#   nominal  the station and four vehicles fly the scenario; the checks
#            (docker/check_results.py): metrics.json finite, the formation
#            assembled, no collision, separation > 0.7 m, tracking error < 1.5 m,
#            one tlog per vehicle; the web view answered on its published port,
#            and vehicle 1's API link reached the host at the network's gateway
#   kill     vehicle 2's container is killed (SIGKILL) 12 s into formation
#            flight: the station must log `gcs: vehicle 2 lost` and the three
#            others keep formation (the same checks, vehicle 2 lost)
# After each flight its results are copied out of the station's container,
# its containers, network and volume are removed, and none may be left.
#
#   docker/fly.sh [--engine podman|docker] [--debian-base | --base IMAGE]
#                 [--image NAME] [--no-build | --build-only] [--scenario NAME|FILE]
#                 [--flights nominal,kill] [--out DIR]
#
# --debian-base  build on a Debian bookworm base made by docker/debian-base.sh
#                (debootstrap; reused when present), for a machine without
#                Docker Hub; otherwise BASE is --base, default the official
#                python:3.11-slim
# --image        the image built and flown (default swarm-sitl:latest)
# --scenario     what the station flies: a built-in name (paper-dynamic: 100 s)
#                or a file of docker/scenarios/ (default paper-dynamic-40s.toml,
#                paper-dynamic's first 40 s)
# --out          where each flight's results and logs go (default runs/docker-fly)
# --build-only   build the images and fly nothing (.ci/run starts it early)
#
# Builds on one machine take turns (flock on /tmp/swarm-sitl-build.lock): a
# second run waits for the first one's build, then finds its layers cached.
#
# Every run has names of its own (compose project swarm-fly-PID-FLIGHT, a free
# 172.28.N.0/24 for its bridge, its ports published on a 127.x.y.z address of
# its own), so that runs can go side by side; whatever it started is removed on
# every exit path. Needs: docker with its compose plugin, or podman with
# podman-compose 1.1 or later (pip install podman-compose).
set -euo pipefail

here=$(cd "$(dirname "$0")" && pwd)
root=$(dirname "$here")
compose_file="$here/compose.yaml"

engine=""
base=""
debian_base=0
image="swarm-sitl:latest"
build=1
scenario="paper-dynamic-40s.toml"
flights="nominal,kill"
out="$root/runs/docker-fly"
kill_vehicle=2
kill_after_s=12
while [ $# -gt 0 ]; do
  case "$1" in
    --engine) engine="$2"; shift 2 ;;
    --base) base="$2"; shift 2 ;;
    --debian-base) debian_base=1; shift ;;
    --image) image="$2"; shift 2 ;;
    --no-build) build=0; shift ;;
    --build-only) flights=""; shift ;;
    --scenario) scenario="$2"; shift 2 ;;
    --flights) flights="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    -h|--help) sed -n '2,/^set -e/{/^set -e/!p;}' "$0"; exit 0 ;;
    *) echo "fly.sh: unknown argument $1 (--help)" >&2; exit 2 ;;
  esac
done

say() { echo "fly: $*"; }
fail() { echo "fly: FAILED: $*" >&2; exit 1; }

# shellcheck source=docker/engine.sh
. "$here/engine.sh"
swarm_engine "$engine"
if [ -n "$flights" ]; then swarm_compose; else COMPOSE=(none); fi
say "engine $ENGINE ($("$ENGINE" --version 2>/dev/null | head -n 1)), compose: ${COMPOSE[*]}"

# --- what the station flies, and for how long -------------------------------
case "$scenario" in
  */*) fail "--scenario takes a built-in name or a file name of docker/scenarios/, not a path" ;;
  *.toml)
    [ -f "$here/scenarios/$scenario" ] || fail "no docker/scenarios/$scenario"
    duration_s=$(sed -n 's/^duration_s *= *\([0-9.]*\).*/\1/p' "$here/scenarios/$scenario" | head -n 1)
    station_scenario="/home/pilot/scenarios/$scenario" ;;
  *) duration_s=""; station_scenario="$scenario" ;;
esac

# --- the image ---------------------------------------------------------------
if [ "$build" = 1 ]; then
  if command -v flock >/dev/null 2>&1; then
    exec 9>"${TMPDIR:-/tmp}/swarm-sitl-build.lock"
    flock 9
  fi
  if [ "$debian_base" = 1 ]; then
    t0=$(date +%s)
    bash "$here/debian-base.sh" --engine "$ENGINE"
    say "base image localhost/swarm-sitl-base ready in $(( $(date +%s) - t0 )) s"
    base="localhost/swarm-sitl-base"
  fi
  build_args=(-f "$here/Dockerfile" -t "$image")
  [ -n "$base" ] && build_args+=(--build-arg "BASE=$base")
  # pip inside the build trusts what the host's pip trusts (a TLS-inspecting
  # proxy's CA, say): the first CA bundle named by SWARM_PIP_CA, PIP_CERT,
  # REQUESTS_CA_BUNDLE or /etc/pip.conf goes in as the build secret pip-ca
  ca=""
  for c in "${SWARM_PIP_CA:-}" "${PIP_CERT:-}" "${REQUESTS_CA_BUNDLE:-}" \
    "$(sed -n 's/^cert *= *//p' /etc/pip.conf 2>/dev/null | head -n 1)"; do
    if [ -n "$c" ] && [ -r "$c" ]; then ca="$c"; break; fi
  done
  [ -n "$ca" ] && build_args+=(--secret "id=pip-ca,src=$ca")
  [ "$ENGINE" = docker ] && export DOCKER_BUILDKIT=1
  t0=$(date +%s)
  say "building $image${base:+ on $base}${ca:+ (pip trusts $ca)}"
  mkdir -p "$out"
  if ! "$ENGINE" build "${build_args[@]}" "$root" >"$out/build.log" 2>&1; then
    tail -n 40 "$out/build.log" >&2
    fail "the image did not build (log: $out/build.log)"
  fi
  say "image built in $(( $(date +%s) - t0 )) s"
  if command -v flock >/dev/null 2>&1; then exec 9>&-; fi
fi
size=$("$ENGINE" image inspect "$image" --format '{{.Size}}') || fail "no image $image"
say "image $image: $(( size / 1000000 )) MB"
[ -n "$flights" ] || { say "image ready; no flights asked for"; exit 0; }
if [ -z "$duration_s" ]; then
  duration_s=$("$ENGINE" run --rm "$image" scenarios |
    awk -v n="$scenario" '$1 == n { for (i = 2; i < NF; i++) if ($(i + 1) == "s") { print $i; exit } }')
  [ -n "$duration_s" ] || fail "the image has no built-in scenario $scenario"
fi

# --- names of this run's own -------------------------------------------------
# a /24 that no route and no network of the engine uses yet
in_use=$( (command -v ip >/dev/null 2>&1 && ip -4 route show) || true
          "$ENGINE" network ls -q | xargs -r "$ENGINE" network inspect 2>/dev/null || true)
net=""
for _ in $(seq 1 50); do
  n=$(( RANDOM % 254 + 1 ))
  case "$in_use" in *"172.28.$n."*) continue ;; esac
  net="172.28.$n"; break
done
[ -n "$net" ] || fail "no free 172.28.N.0/24 found"
publish_ip="127.$(( RANDOM % 200 + 20 )).$(( RANDOM % 250 + 1 )).$(( RANDOM % 250 + 1 ))"
export SWARM_NET="$net" SWARM_PUBLISH_IP="$publish_ip" SWARM_IMAGE="$image" \
  SWARM_SCENARIO="$station_scenario"
say "network $net.0/24, ports published on $publish_ip; station flies $station_scenario ($duration_s s)"

projects=()
compose() { "${COMPOSE[@]}" -p "$1" -f "$compose_file" "${@:2}"; }
labelled() { # KIND PROJECT: the ids of the engine's containers/networks/volumes of PROJECT
  case "$1" in
    container) "$ENGINE" ps -aq --filter "label=com.docker.compose.project=$2" ;;
    *) "$ENGINE" "$1" ls -q --filter "label=com.docker.compose.project=$2" ;;
  esac
}
down() { # PROJECT: remove everything of it, whatever state it is in
  compose "$1" down --volumes --timeout 5 >/dev/null 2>&1 || true
  labelled container "$1" | xargs -r "$ENGINE" rm -f >/dev/null 2>&1 || true
  labelled network "$1" | xargs -r "$ENGINE" network rm >/dev/null 2>&1 || true
  labelled volume "$1" | xargs -r "$ENGINE" volume rm -f >/dev/null 2>&1 || true
  if [ "$ENGINE" = podman ]; then "$ENGINE" pod rm -f "pod_$1" >/dev/null 2>&1 || true; fi
}
cleanup() {
  local p
  for p in "${projects[@]}"; do down "$p"; done
}
trap cleanup EXIT
trap 'exit 130' INT TERM

container_of() { # PROJECT SERVICE
  "$ENGINE" ps -aq --filter "label=com.docker.compose.project=$1" \
    --filter "label=com.docker.compose.service=$2" | head -n 1
}
state_of() { "$ENGINE" inspect --format '{{.State.Status}}' "$1" 2>/dev/null || echo gone; }
wait_log() { # CONTAINER TEXT TIMEOUT_S: until the container's log holds TEXT
  local deadline=$(( $(date +%s) + $3 ))
  while [ "$(date +%s)" -lt "$deadline" ]; do
    "$ENGINE" logs "$1" 2>&1 | grep -qF -- "$2" && return 0
    [ "$(state_of "$1")" = running ] || break
    sleep 0.5
  done
  "$ENGINE" logs "$1" 2>&1 | grep -qF -- "$2"
}

web_answers() { # URL: HTTP 200 from the published web view
  if command -v curl >/dev/null 2>&1; then
    [ "$(curl -s -o /dev/null -m 5 -w '%{http_code}' "$1")" = 200 ]
  elif command -v python3 >/dev/null 2>&1; then
    python3 -c 'import sys, urllib.request; sys.exit(urllib.request.urlopen(sys.argv[1], timeout=5).status != 200)' "$1"
  else
    return 2
  fi
}

api_link_reaches_host() { # ADDRESS PORT: a MAVLink 2 datagram arrives there within 10 s
  command -v python3 >/dev/null 2>&1 || return 2
  python3 - "$1" "$2" <<'EOF'
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
try:
    s.bind((sys.argv[1], int(sys.argv[2])))
except OSError:
    sys.exit(3)  # the gateway lives elsewhere (a VM of Docker Desktop)
s.settimeout(10.0)
try:
    data, _ = s.recvfrom(65535)
except OSError:
    sys.exit(1)
sys.exit(0 if data[:1] == b"\xfd" else 1)
EOF
}

fly() { # FLIGHT: nominal | kill
  local flight="$1" project="swarm-fly-$$-$1" dest="$out/$1" gcs victim t0 rc status
  projects+=("$project")
  rm -rf "$dest"; mkdir -p "$dest/logs"
  say "$flight: compose up (project $project)"
  t0=$(date +%s)
  compose "$project" up -d --no-build >"$dest/logs/compose-up.log" 2>&1 || {
    cat "$dest/logs/compose-up.log" >&2; fail "$flight: compose up failed"; }
  gcs=$(container_of "$project" gcs)
  [ -n "$gcs" ] || fail "$flight: no station container"
  wait_log "$gcs" "armed in formation mode" 180 || {
    "$ENGINE" logs "$gcs" >&2 || true; fail "$flight: the vehicles did not arm"; }
  say "$flight: armed in formation mode after $(( $(date +%s) - t0 )) s"
  if [ "$flight" = nominal ]; then
    local web="http://$publish_ip:8080/" ok=0
    web_answers "$web" || ok=$?
    case "$ok" in
      0) say "$flight: the web view answers at $web (published port)" ;;
      2) say "$flight: the web view not checked (neither curl nor python3 here)" ;;
      *) fail "$flight: no web view at $web" ;;
    esac
    ok=0; api_link_reaches_host "$net.1" 14541 || ok=$?
    case "$ok" in
      0) say "$flight: vehicle 1's API link reaches the host at $net.1:14541 (MAVSDK's udpin port)" ;;
      2) say "$flight: the API link not checked (no python3 here)" ;;
      3) say "$flight: the API link not checked ($net.1 is no address of this host)" ;;
      *) fail "$flight: nothing from vehicle 1's API link at $net.1:14541" ;;
    esac
  else
    sleep "$kill_after_s"
    victim=$(container_of "$project" "vehicle-$kill_vehicle")
    "$ENGINE" kill "$victim" >/dev/null
    local killed_at; killed_at=$(date +%s)
    say "$flight: vehicle $kill_vehicle's container killed"
    wait_log "$gcs" "gcs: vehicle $kill_vehicle lost" 30 || fail "$flight: the station did not mark vehicle $kill_vehicle lost"
    say "$flight: the station logged 'gcs: vehicle $kill_vehicle lost' within $(( $(date +%s) - killed_at )) s"
  fi
  local deadline=$(( $(date +%s) + ${duration_s%.*} + 240 ))
  while [ "$(state_of "$gcs")" = running ]; do
    [ "$(date +%s)" -lt "$deadline" ] || fail "$flight: the station did not finish"
    sleep 2
  done
  rc=$("$ENGINE" inspect --format '{{.State.ExitCode}}' "$gcs")
  say "$flight: the station exited ($rc) after $(( $(date +%s) - t0 )) s"
  local c
  for c in $(labelled container "$project"); do
    "$ENGINE" logs "$c" >"$dest/logs/$("$ENGINE" inspect --format '{{.Name}}' "$c" | tr -d /).log" 2>&1 || true
  done
  [ "$rc" = 0 ] || { tail -n 20 "$dest"/logs/*gcs*.log >&2; fail "$flight: the station exited with $rc"; }
  "$ENGINE" cp "$gcs:/home/pilot/runs/mission/." "$dest/" || fail "$flight: no results to copy"
  down "$project"
  [ -z "$(labelled container "$project")" ] || fail "$flight: containers left after compose down"
  [ -z "$(labelled network "$project")" ] || fail "$flight: its network left after compose down"
  say "$flight: results in $dest; no container, network or volume left"
  local lost=()
  [ "$flight" = kill ] && lost=(--lost "$kill_vehicle")
  status=0
  tar -C "$dest" -c metrics.json trajectory.npz tlogs |
    "$ENGINE" run --rm -i --entrypoint python "$image" -c "$(cat "$here/check_results.py")" \
      --label "$flight" --vehicles 4 --duration "$duration_s" ${lost[@]+"${lost[@]}"} || status=$?
  [ "$status" = 0 ] || fail "$flight: the results fail their checks"
}

IFS=, read -r -a flight_list <<<"$flights"
for f in ${flight_list[@]+"${flight_list[@]}"}; do
  case "$f" in nominal|kill) fly "$f" ;; *) fail "unknown flight $f (nominal, kill)" ;; esac
done
say "all flights passed"
