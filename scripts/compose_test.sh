#!/usr/bin/env bash
# End-to-end test of docker-compose.yml (`make compose-test`): build the images, run the stack, wait until every
# service's health check passes, post a plan, wait for it to succeed, download its video, tear everything down.
#
# It runs its own Docker daemon (Debian's docker.io) with its data, its socket and its containers under a temp dir,
# without a bridge network or iptables rules, so it disturbs nothing else on the machine. Every container uses the
# host network and listens on 127.0.0.1 only, on ports chosen at run time. Where the base image cannot be pulled,
# a Debian base is made with debootstrap from the machine's apt mirror and cached under ~/.cache/lvp.
#
# Environment: BASE_IMAGE (build from this image instead of pulling or making one), STORAGE_DRIVER (overlay2 on a
# tmpfs by default, vfs on disk as the fallback), TMPFS_SIZE (12g), KEEP_WORK=1 (keep the logs in the temp dir),
# COMPOSE_S3=1 (the `s3` profile: radosgw's image too, and every service on LVP_STORE=s3://lvp/artifacts).
set -euo pipefail

REPO=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
CACHE=${XDG_CACHE_HOME:-$HOME/.cache}/lvp
# Debian's client and daemon, by full path: /usr/local/bin may hold a newer docker CLI that is no match for it.
DOCKER=/usr/bin/docker
DOCKERD=/usr/sbin/dockerd
COMPOSE=/usr/bin/docker-compose
PROJECT=lvp-compose-test
APP_SERVICES=(gateway planner extractor executor webhooks)
API_KEY="compose-test-$RANDOM$RANDOM"
PLAN_TIMEOUT_S=300
HEALTH_TIMEOUT_S=300
T0=$SECONDS

log() { printf '[compose-test %4ds] %s\n' "$((SECONDS - T0))" "$*" >&2; }
die() { log "FAILED: $*"; exit 1; }

# --- 1. Tools -------------------------------------------------------------------------------------------------------

install_tools() {
  if dpkg -s docker.io docker-compose debootstrap >/dev/null 2>&1; then return; fi
  [[ $(id -u) == 0 ]] || die "docker.io, docker-compose and debootstrap are missing and installing them needs root"
  log "installing Debian's docker.io, docker-compose and debootstrap"
  # The package would start the system Docker service; a policy-rc.d that says no keeps it stopped.
  local policy=/usr/sbin/policy-rc.d added_policy=
  if [[ ! -e $policy ]]; then
    printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod +x "$policy" && added_policy=1
  fi
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends \
    -o DPkg::Lock::Timeout=300 docker.io docker-compose debootstrap >/dev/null
  [[ -z $added_policy ]] || rm -f "$policy"
}

# --- 2. A private Docker daemon -------------------------------------------------------------------------------------

# Temp dirs of earlier runs that were killed before their trap ran (their marker names the script's pid): stop the
# daemon such a run left behind, if it still runs from that dir, and remove the dir with its images.
sweep_stale_runs() {
  local dir owner pid
  for dir in /tmp/lvp-compose.*; do
    [[ -f $dir/.lvp-compose-test ]] || continue
    owner=$(cat "$dir/.lvp-compose-test")
    if [[ -n $owner ]] && kill -0 "$owner" 2>/dev/null; then continue; fi # a run in progress
    log "removing $dir, left by an earlier run"
    pid=$(cat "$dir/dockerd.pid" 2>/dev/null || true)
    if [[ -n $pid ]] && tr '\0' ' ' <"/proc/$pid/cmdline" 2>/dev/null | grep -qF -- "--data-root $dir/data"; then
      kill "$pid" && sleep 5
    fi
    umount_under "$dir"
    rm -rf --one-file-system "$dir"
  done
}

umount_under() {
  local mnt
  # Deepest first; a daemon that died hard can leave shm and netns mounts behind.
  awk -v root="$1/" 'index($2, root) == 1 {print $2}' /proc/mounts | sort -r | while read -r mnt; do
    umount -l "$mnt" || true
  done
}

# Images live on a tmpfs under $WORK: a build writes a few GB of small files, and deleting them from this disk
# afterwards took minutes (16 min for vfs's copies on a busy machine, 4 min for overlay2's). overlay2 keeps a layer
# as a diff; where it (or the tmpfs) does not work, the daemon falls back to vfs, a full copy per layer, on disk.
start_dockerd() {
  local driver=${STORAGE_DRIVER:-overlay2}
  echo '{}' >"$WORK/daemon.json" # no /etc/docker/daemon.json settings leak in
  mkdir -p "$WORK/data"
  if [[ $driver != vfs ]]; then
    mount -t tmpfs -o "size=${TMPFS_SIZE:-12g},mode=0700" lvp-compose-test "$WORK/data" ||
      log "no tmpfs for the images: they go to disk"
  fi
  run_dockerd "$driver" && return
  [[ $driver != vfs ]] || die "dockerd did not start"
  log "dockerd with $driver did not start: trying vfs on disk"
  umount_under "$WORK"
  rm -rf --one-file-system "${WORK:?}/data" "$WORK/exec"
  run_dockerd vfs || die "dockerd did not start"
}

run_dockerd() { # run_dockerd DRIVER: 0 once the daemon answers, 1 if it exits or does not answer in 30 s
  log "starting dockerd ($1, no bridge, no iptables) under $WORK"
  "$DOCKERD" --config-file "$WORK/daemon.json" --data-root "$WORK/data" --exec-root "$WORK/exec" \
    --pidfile "$WORK/dockerd.pid" --host "unix://$WORK/docker.sock" \
    --bridge=none --iptables=false --ip6tables=false --ip-forward=false --ip-masq=false \
    --userland-proxy=false --storage-driver="$1" >"$WORK/dockerd.log" 2>&1 &
  DOCKERD_PID=$!
  export DOCKER_HOST="unix://$WORK/docker.sock"
  local i
  for i in $(seq 60); do
    if "$DOCKER" version >/dev/null 2>&1; then return 0; fi
    kill -0 "$DOCKERD_PID" 2>/dev/null || break
    sleep 0.5
  done
  tail -n 20 "$WORK/dockerd.log" >&2
  stop_dockerd
  DOCKERD_PID=
  return 1
}

stop_dockerd() {
  [[ -n ${DOCKERD_PID:-} ]] || return 0
  kill "$DOCKERD_PID" 2>/dev/null || return 0
  local i
  for i in $(seq 40); do kill -0 "$DOCKERD_PID" 2>/dev/null || return 0; sleep 0.5; done
  kill -9 "$DOCKERD_PID" 2>/dev/null || true
}

# --- 3. Base images -------------------------------------------------------------------------------------------------

# The first Debian mirror in the machine's apt sources (deb822 .sources or one-line .list files).
apt_mirror() {
  local uri
  uri=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk '/^URIs:/ {print $2}' | grep -v security | head -n1)
  if [[ -z $uri ]]; then
    uri=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null |
      awk '$1 == "deb" && $2 !~ /^\[/ {print $2} $1 == "deb" && $2 ~ /^\[/ {print $3}' | grep -v security | head -n1)
  fi
  echo "${uri:-http://deb.debian.org/debian}"
}

# A Debian bookworm root file system with python3 (3.11) and this machine's CA bundle (so that pip inside a build
# trusts the same certificates as pip here), as a tarball cached per CA bundle.
debian_base_tarball() {
  local ca_sum tarball rootfs mirror
  ca_sum=$(sha256sum /etc/ssl/certs/ca-certificates.crt | cut -c1-12)
  tarball="$CACHE/debian-bookworm-python3-$ca_sum.tar"
  if [[ ! -s $tarball ]]; then
    mirror=$(apt_mirror)
    rootfs="$WORK/rootfs"
    log "making a Debian base with debootstrap from $mirror (about a minute, cached in $CACHE)"
    debootstrap --variant=minbase --include=python3,python3-venv,python3-pip,ca-certificates \
      bookworm "$rootfs" "$mirror" >"$WORK/debootstrap.log" 2>&1 || { tail -n 30 "$WORK/debootstrap.log" >&2; die "debootstrap"; }
    cp /etc/ssl/certs/ca-certificates.crt "$rootfs/etc/ssl/certs/ca-certificates.crt"
    # As in Debian's official images: package scripts in a build never start services.
    printf '#!/bin/sh\nexit 101\n' >"$rootfs/usr/sbin/policy-rc.d" && chmod +x "$rootfs/usr/sbin/policy-rc.d"
    rm -rf "$rootfs"/var/cache/apt/archives/*.deb "$rootfs"/var/lib/apt/lists/* \
      "$rootfs"/usr/share/doc/* "$rootfs"/usr/share/man/* "$rootfs"/usr/share/locale/*
    mkdir -p "$CACHE"
    rm -f "$CACHE"/debian-bookworm-python3-*.tar # bases made for an older CA bundle
    tar --numeric-owner -C "$rootfs" -cf "$tarball.partial" .
    mv "$tarball.partial" "$tarball"
    rm -rf --one-file-system "$rootfs"
  fi
  echo "$tarball"
}

# Sets BASE_IMAGE (build argument of every image) and LOCAL_REDIS (1: build redis from docker/Dockerfile).
prepare_base_images() {
  LOCAL_REDIS=1
  if [[ -n ${BASE_IMAGE:-} ]]; then
    log "base image from the environment: $BASE_IMAGE"
  elif "$DOCKER" pull -q python:3.11-slim >/dev/null 2>&1; then
    BASE_IMAGE=python:3.11-slim
    if "$DOCKER" pull -q redis:7 >/dev/null 2>&1; then LOCAL_REDIS=; fi
  else
    log "python:3.11-slim cannot be pulled: using a local Debian base"
    local tarball
    tarball=$(debian_base_tarball)
    BASE_IMAGE=lvp-base:bookworm
    # An imported image has no environment: give it the PATH every Debian image has.
    "$DOCKER" import --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
      --change 'ENV LANG=C.UTF-8' - "$BASE_IMAGE" <"$tarball" >/dev/null
  fi
  export BASE_IMAGE
}

# --- 4. The stack on the host network -------------------------------------------------------------------------------

free_port() {
  python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'
}

# Every service on the host network, listening on 127.0.0.1: no bridge network, no published ports.
write_override() {
  local service
  {
    # The project's default network is the host's: compose would otherwise create a bridge network for it,
    # even though no service joins it.
    echo "networks: {default: {external: true, name: host}}"
    echo "services:"
    echo "  redis:"
    echo "    network_mode: host"
    echo "    command: [redis-server, --appendonly, 'yes', --dir, /data, --bind, 127.0.0.1, --port, '$REDIS_PORT']"
    echo "    healthcheck: {test: [CMD, redis-cli, -p, '$REDIS_PORT', ping]}"
    if [[ -n $LOCAL_REDIS ]]; then
      echo "    image: $PROJECT/redis"
      echo "    build: {context: ., dockerfile: docker/Dockerfile, target: redis, network: host,"
      echo "            args: {BASE_IMAGE: '$BASE_IMAGE'}}"
    fi
    if [[ -n ${COMPOSE_S3:-} ]]; then
      echo "  s3:"
      echo "    network_mode: host"
      echo "    build: {network: host}"
      echo "    environment: {S3_TEST_RGW_ADDR: 127.0.0.1, S3_TEST_PORT: '$S3_PORT'}"
    fi
    for service in "${APP_SERVICES[@]}"; do
      echo "  $service:"
      echo "    network_mode: host"
      echo "    build: {network: host}"
      echo "    environment:"
      echo "      LVP_REDIS_URL: redis://127.0.0.1:$REDIS_PORT/0"
      if [[ -n ${COMPOSE_S3:-} ]]; then
        echo "      LVP_STORE: s3://lvp/artifacts"
        echo "      LVP_S3_ENDPOINT_URL: http://127.0.0.1:$S3_PORT"
      fi
      if [[ $service == gateway ]]; then
        echo "      LVP_HOST: 127.0.0.1"
        echo "      LVP_PORT: '$GATEWAY_PORT'"
        echo "      LVP_API_KEYS: '$API_KEY'"
        echo "      LVP_ALLOW_ANONYMOUS: 'false'"
      fi
    done
  } >"$WORK/compose.host-network.yml"
  # docker-compose 1.x can add to a service's ports but not remove them, and the daemon refuses published ports
  # on the host network: resolve both files into one and drop the ports there (with Debian's python3, which has
  # PyYAML because docker-compose needs it).
  compose_files config | /usr/bin/python3 -c '
import sys, yaml
config = yaml.safe_load(sys.stdin)
for service in config["services"].values():
    service.pop("ports", None)
yaml.safe_dump(config, sys.stdout, sort_keys=False)' >"$WORK/compose.test.yml"
}

compose_files() {
  "$COMPOSE" --project-name "$PROJECT" --project-directory "$REPO" \
    -f "$REPO/docker-compose.yml" -f "$WORK/compose.host-network.yml" "$@"
}

compose() {
  "$COMPOSE" --project-name "$PROJECT" --project-directory "$REPO" -f "$WORK/compose.test.yml" \
    ${COMPOSE_S3:+--profile s3} "$@"
}

show_logs() {
  log "container logs:"
  compose ps >&2 || true
  compose logs --no-color --tail 200 >&2 || true
}

# --- 5. One plan through HTTP ---------------------------------------------------------------------------------------

api() { # api METHOD PATH [curl args...]: the response body on stdout; fails on a non-2xx answer
  local method=$1 path=$2
  shift 2
  curl --silent --show-error --fail-with-body --noproxy '*' --max-time 30 -X "$method" \
    -H "Authorization: Bearer $API_KEY" "http://127.0.0.1:$GATEWAY_PORT$path" "$@"
}

json_field() { python3 -c 'import json, sys; print(json.load(sys.stdin)[sys.argv[1]])' "$1"; }

example_image() {
  if [[ -s $REPO/examples/tabletop.png ]]; then echo "$REPO/examples/tabletop.png"; return; fi
  # No example in this checkout: any real PNG will do (640x480, a grey table top and a darker band).
  python3 - "$WORK/input.png" <<'PY'
import struct, sys, zlib
w, h = 640, 480
rows = b"".join(b"\0" + bytes((90, 80, 70) if y > 300 else (200, 200, 190)) * w for y in range(h))
def chunk(kind, data):
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))
png = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
png += chunk(b"IDAT", zlib.compress(rows)) + chunk(b"IEND", b"")
open(sys.argv[1], "wb").write(png)
PY
  echo "$WORK/input.png"
}

# Every service's health check (docker-compose.yml): Redis answers, each worker heartbeats in Redis, and the gateway's
# /readyz answers 200 (Redis, a worker on every queue, free space), so a worker that cannot start fails here.
wait_for_health() {
  local service id state deadline=$((SECONDS + HEALTH_TIMEOUT_S)) pending
  while :; do
    pending=()
    for service in redis "${APP_SERVICES[@]}"; do
      id=$(compose ps -q "$service")
      state=$("$DOCKER" inspect --format \
        '{{.State.Status}}{{if .State.Health}}, {{.State.Health.Status}}{{else}}, no health check{{end}}' \
        "$id" 2>/dev/null || echo "no container")
      [[ $state == "running, healthy" ]] || pending+=("$service ($state)")
      # Unhealthy may pass again (a worker restarted by its policy): only the deadline decides.
    done
    ((${#pending[@]} == 0)) && break
    if ((SECONDS >= deadline)); then
      for service in "${APP_SERVICES[@]}"; do
        "$DOCKER" inspect --format "$service: {{json .State.Health}}" "$(compose ps -q "$service")" >&2 || true
      done
      die "not healthy after ${HEALTH_TIMEOUT_S}s: ${pending[*]}"
    fi
    sleep 2
  done
  log "every service healthy ($(curl --silent --noproxy '*' --max-time 2 "http://127.0.0.1:$GATEWAY_PORT/readyz"))"
}

run_plan() {
  local image plan id status deadline
  image=$(example_image)
  # cli.main.EXAMPLE_SEED: a seed whose plan the Panda's default calibration reaches (some seeds' plans it cannot).
  plan=$(api POST /v1/plans -F "image=@$image;type=image/png" -F "instruction=pick up the cup" -F seed=7) ||
    die "POST /v1/plans: $plan"
  id=$(json_field id <<<"$plan")
  log "plan $id accepted; waiting for it to succeed (at most ${PLAN_TIMEOUT_S}s)"
  deadline=$((SECONDS + PLAN_TIMEOUT_S))
  while :; do
    plan=$(api GET "/v1/plans/$id") || die "GET /v1/plans/$id: $plan"
    status=$(json_field status <<<"$plan")
    case $status in
      succeeded) break ;;
      failed | canceled) die "plan $id ended $status: $plan" ;;
    esac
    ((SECONDS < deadline)) || die "plan $id still $status after ${PLAN_TIMEOUT_S}s: $plan"
    sleep 2
  done
  log "plan $id succeeded; downloading its video"
  api GET "/v1/plans/$id/video" -o "$WORK/video.mp4" || die "GET /v1/plans/$id/video"
  # An MP4 starts with its ftyp box: 4 bytes of size, then the type.
  [[ -s $WORK/video.mp4 && $(head -c 8 "$WORK/video.mp4" | tail -c 4) == ftyp ]] ||
    die "the video of plan $id is not an MP4 ($(stat -c %s "$WORK/video.mp4") bytes)"
  log "video: $(stat -c %s "$WORK/video.mp4") bytes, MP4"
}

# --- Main -----------------------------------------------------------------------------------------------------------

cleanup() {
  local rc=$?
  trap - EXIT INT TERM
  if ((rc != 0)) && [[ -n ${STACK_UP:-} ]]; then show_logs; fi
  if [[ -n ${DOCKERD_PID:-} ]]; then
    log "tearing down the stack and the daemon"
    compose down --volumes --timeout 10 >/dev/null 2>&1 || true
    stop_dockerd
  fi
  if [[ -n ${WORK:-} ]]; then
    umount_under "$WORK" # the images' tmpfs, and what a daemon that died hard left mounted
    [[ -n ${KEEP_WORK:-} ]] || rm -rf --one-file-system "$WORK"
  fi
  if ((rc == 0)); then log "passed"; else log "failed (exit $rc)"; fi
  exit "$rc"
}

main() {
  install_tools
  sweep_stale_runs
  WORK=$(mktemp -d /tmp/lvp-compose.XXXXXX)
  echo $$ >"$WORK/.lvp-compose-test"
  trap cleanup EXIT
  trap 'exit 130' INT TERM
  export DOCKER_CONFIG="$WORK/client" # the client's own settings and credentials, not the user's

  start_dockerd
  prepare_base_images
  REDIS_PORT=$(free_port)
  GATEWAY_PORT=$(free_port)
  while [[ $GATEWAY_PORT == "$REDIS_PORT" ]]; do GATEWAY_PORT=$(free_port); done
  S3_PORT=$(free_port)
  while [[ $S3_PORT == "$REDIS_PORT" || $S3_PORT == "$GATEWAY_PORT" ]]; do S3_PORT=$(free_port); done
  write_override

  # The GPU planner is never built here (PyPI's CUDA torch is several GB), nor the s3 profile's radosgw; their
  # services must still be valid.
  compose_files --profile gpu --profile s3 config --quiet ||
    die "docker-compose.yml with the gpu and s3 profiles is not valid"

  # BuildKit (through the docker CLI, which compose finds on PATH: Debian's, not /usr/local/bin's) builds only the
  # stages a target needs and commits no layer for metadata steps; the images build side by side, sharing the base.
  mkdir -p "$WORK/bin" && ln -s "$DOCKER" "$WORK/bin/docker"
  export PATH="$WORK/bin:$PATH" COMPOSE_DOCKER_CLI_BUILD=1 DOCKER_BUILDKIT=1
  log "building the images from $BASE_IMAGE (log: $WORK/build.log)"
  compose build --parallel --progress plain >"$WORK/build.log" 2>&1 ||
    { tail -n 60 "$WORK/build.log" >&2; die "docker-compose build"; }
  log "images built"

  STACK_UP=1
  compose up --detach --no-build >&2
  log "stack up: redis on 127.0.0.1:$REDIS_PORT, gateway on 127.0.0.1:$GATEWAY_PORT"
  wait_for_health
  run_plan
}

# Sourcing the file (to try one step by hand) defines the functions and runs nothing.
if [[ ${BASH_SOURCE[0]} == "$0" ]]; then main "$@"; fi
