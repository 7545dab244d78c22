#!/usr/bin/env bash
# A real S3 server for the tests: a one-node Ceph cluster (Debian's ceph-mon, ceph-mgr, ceph-osd) with the RADOS
# Gateway (radosgw, beast frontend) in front of it, all in one temp dir, on one address (127.0.0.1 by default).
#
#   scripts/s3_test_server.sh start   start it (installs the packages with apt when missing), print the env to use
#   scripts/s3_test_server.sh env     print the env of the running server (shell `export` lines)
#   scripts/s3_test_server.sh stop    stop every daemon it started and remove its dir
#   scripts/s3_test_server.sh serve   start, then stay in the foreground until SIGTERM, then stop (a container's CMD)
#
# The cluster has one monitor and one manager, one OSD on memstore (objects in the OSD's memory: nothing written to
# disk, nothing to format), pools of size 1, and no authentication (auth none: no keyrings, no cephx). radosgw
# gets a user with fixed keys and one bucket. Started this way it is ready in about 10-20 s.
#
# Environment:
#   S3_TEST_DIR     its dir, pid files, logs and env file (default /tmp/lvp-s3-test); one server per dir
#   S3_TEST_HOST    address every daemon binds (default 127.0.0.1; the multi-host test passes a namespace address)
#   S3_TEST_RGW_ADDR  address radosgw alone binds (default S3_TEST_HOST; the compose image: 0.0.0.0)
#   S3_TEST_PORT    radosgw's port (default: a free one)
#   S3_TEST_BUCKET  the bucket it creates (default lvp-test)
#   S3_TEST_MEMORY_MB  the OSD's memstore size (default 2048)
#   S3_TEST_ACCESS_KEY, S3_TEST_SECRET_KEY  the user's keys (defaults: fixed test keys)
#
# The env it prints (the store tests read these names; LVP_STORE and LVP_S3_ENDPOINT_URL point the service at it):
#   LVP_TEST_S3_ENDPOINT, LVP_TEST_S3_BUCKET, LVP_TEST_S3_ACCESS_KEY, LVP_TEST_S3_SECRET_KEY, LVP_TEST_S3_REGION,
#   AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, AWS_DEFAULT_REGION
set -euo pipefail

DIR=${S3_TEST_DIR:-/tmp/lvp-s3-test}
HOST=${S3_TEST_HOST:-127.0.0.1}
BUCKET=${S3_TEST_BUCKET:-lvp-test}
MEMORY_MB=${S3_TEST_MEMORY_MB:-2048}
RGW_ADDR=${S3_TEST_RGW_ADDR:-$HOST}
ACCESS_KEY=${S3_TEST_ACCESS_KEY:-lvptestaccesskey}
SECRET_KEY=${S3_TEST_SECRET_KEY:-lvptestsecretkey0123456789}
EMPTY_SHA256=e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855 # curl signs no payload hash itself
REGION=us-east-1 # radosgw's default zonegroup answers to any region name in a signature; boto3 needs one
PACKAGES=(ceph-mon ceph-mgr ceph-osd radosgw ceph-common)
T0=$SECONDS

log() { printf '[s3-test-server %3ds] %s\n' "$((SECONDS - T0))" "$*" >&2; }
die() {
  log "FAILED: $*"
  if [[ -n ${STARTING:-} ]]; then
    log "last lines of the logs in $DIR/log:"
    tail -n 5 "$DIR"/log/*.log >&2 || true
    stop
  fi
  exit 1
}

install_packages() {
  local missing=() pkg
  for pkg in "${PACKAGES[@]}"; do dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg"); done
  ((${#missing[@]} == 0)) && return
  [[ $(id -u) == 0 ]] || die "${missing[*]} missing, and installing them needs root"
  log "installing Debian's ${missing[*]}"
  # The packages would start the system's ceph services; a policy-rc.d that says no keeps them stopped.
  local policy=/usr/sbin/policy-rc.d added_policy=
  if [[ ! -e $policy ]]; then
    printf '#!/bin/sh\nexit 101\n' >"$policy" && chmod +x "$policy" && added_policy=1
  fi
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends -o DPkg::Lock::Timeout=300 \
    "${missing[@]}" >/dev/null
  [[ -z $added_policy ]] || rm -f "$policy"
}

free_port() {
  python3 -c 'import socket, sys; s = socket.socket(); s.bind((sys.argv[1], 0)); print(s.getsockname()[1])' "$HOST"
}

write_conf() { # write_conf MON_PORT RGW_PORT
  cat >"$DIR/ceph.conf" <<EOF
[global]
fsid = $(cat /proc/sys/kernel/random/uuid)
mon host = [v2:$HOST:$1]
public addr = $HOST
ms bind msgr1 = false
auth cluster required = none
auth service required = none
auth client required = none
auth supported = none
# Without authentication there is no session key, so no "secure" mode: radosgw asks the monitor for it by default.
ms mon client mode = crc
ms client mode = crc
ms service mode = crc
ms cluster mode = crc
ms mon service mode = crc
ms mon cluster mode = crc
run dir = $DIR/run
admin socket = $DIR/run/\$name.asok
log file = $DIR/log/\$name.log
pid file = $DIR/run/\$name.pid
keyring = /dev/null
client mount timeout = 30
# One OSD, in memory: pools of one replica, few placement groups, no autoscaler (it lives in the manager).
osd pool default size = 1
osd pool default min size = 1
osd pool default pg num = 8
osd pool default pgp num = 8
osd pool default pg autoscale mode = off
mon allow pool size one = true
mon allow pool delete = true
mon max pg per osd = 1000
mon warn on pool no redundancy = false
osd crush chooseleaf type = 0
mon osd full ratio = 0.99
mon osd nearfull ratio = 0.98
osd failsafe full ratio = 0.995

[mon]
mon data = $DIR/mon/\$cluster-\$id
mon cluster log file = $DIR/log/cluster.log

[mgr]
mgr data = $DIR/mgr/\$cluster-\$id
mgr initial modules =

[osd]
osd data = $DIR/osd/\$cluster-\$id
osd objectstore = memstore
memstore device bytes = $((MEMORY_MB * 1024 * 1024))

[client.rgw]
rgw frontends = beast endpoint=$RGW_ADDR:$2
rgw data = $DIR/rgw
rgw enable usage log = false
rgw thread pool size = 64
EOF
}

ceph_cli() { timeout 30 ceph --conf "$DIR/ceph.conf" "$@"; }

wait_for() { # wait_for SECONDS WHAT COMMAND...: until COMMAND succeeds
  local seconds=$1 what=$2 i
  shift 2
  for ((i = 0; i < seconds * 4; i++)); do
    if "$@" >/dev/null 2>&1; then return 0; fi
    sleep 0.25
  done
  die "$what not ready in ${seconds}s (logs in $DIR/log)"
}

osd_up() { ceph_cli osd stat --format json | python3 -c 'import json, sys; sys.exit(json.load(sys.stdin)["num_up_osds"] < 1)'; }

rgw_answers() { curl --silent --noproxy '*' --max-time 2 --output /dev/null "http://$HOST:$RGW_PORT/"; }

write_env() {
  {
    echo "export LVP_TEST_S3_ENDPOINT=http://$HOST:$RGW_PORT"
    echo "export LVP_TEST_S3_BUCKET=$BUCKET"
    echo "export LVP_TEST_S3_ACCESS_KEY=$ACCESS_KEY"
    echo "export LVP_TEST_S3_SECRET_KEY=$SECRET_KEY"
    echo "export LVP_TEST_S3_REGION=$REGION"
    echo "export AWS_ACCESS_KEY_ID=$ACCESS_KEY"
    echo "export AWS_SECRET_ACCESS_KEY=$SECRET_KEY"
    echo "export AWS_DEFAULT_REGION=$REGION"
  } >"$DIR/env"
}

start() {
  if [[ -f $DIR/env ]]; then die "$DIR holds a running server (stop it first, or set S3_TEST_DIR)"; fi
  # A dir left by a failed start is cleared; any other dir with something in it is not ours to delete.
  if [[ -d $DIR && ! -f $DIR/ceph.conf && -n $(ls -A "$DIR") ]]; then die "$DIR is not empty"; fi
  install_packages
  rm -rf "$DIR"
  STARTING=1
  mkdir -p "$DIR"/{run,log,mon,mgr,osd/ceph-0,rgw}
  local mon_port
  mon_port=$(free_port)
  RGW_PORT=${S3_TEST_PORT:-$(free_port)}
  while [[ $RGW_PORT == "$mon_port" ]]; do RGW_PORT=$(free_port); done
  write_conf "$mon_port" "$RGW_PORT"
  local conf=(--conf "$DIR/ceph.conf")

  log "monitor on $HOST:$mon_port"
  monmaptool --create --clobber --fsid "$(awk '/^fsid/ {print $3}' "$DIR/ceph.conf")" \
    --addv a "[v2:$HOST:$mon_port]" "$DIR/monmap" >/dev/null
  ceph-mon "${conf[@]}" --mkfs -i a --monmap "$DIR/monmap" 2>"$DIR/log/mon-mkfs.log" ||
    die "ceph-mon --mkfs: $(tail -n 5 "$DIR/log/mon-mkfs.log")"
  ceph-mon "${conf[@]}" -i a
  wait_for 30 "the monitor" ceph_cli mon stat

  log "manager and OSD (memstore, ${MEMORY_MB} MiB)"
  ceph-mgr "${conf[@]}" -i x 2>>"$DIR/log/mgr-start.log"
  local uuid
  uuid=$(cat /proc/sys/kernel/random/uuid)
  [[ $(ceph_cli osd new "$uuid") == 0 ]] || die "ceph osd new did not give osd.0"
  ceph-osd "${conf[@]}" -i 0 --mkfs --osd-uuid "$uuid" 2>"$DIR/log/osd-mkfs.log" ||
    die "ceph-osd --mkfs: $(tail -n 5 "$DIR/log/osd-mkfs.log")"
  ceph-osd "${conf[@]}" -i 0 2>>"$DIR/log/osd-start.log"
  wait_for 60 "the OSD" osd_up

  log "radosgw on $HOST:$RGW_PORT"
  radosgw "${conf[@]}" -n client.rgw 2>>"$DIR/log/rgw-start.log"
  wait_for 90 "radosgw" rgw_answers
  radosgw-admin "${conf[@]}" user create --uid lvp-test --display-name "LVP tests" \
    --access-key "$ACCESS_KEY" --secret-key "$SECRET_KEY" >"$DIR/log/user.json" ||
    die "radosgw-admin user create"
  curl --silent --show-error --fail --noproxy '*' --max-time 30 -X PUT --aws-sigv4 "aws:amz:$REGION:s3" \
    -H "x-amz-content-sha256: $EMPTY_SHA256" --user "$ACCESS_KEY:$SECRET_KEY" "http://$HOST:$RGW_PORT/$BUCKET" ||
    die "creating the bucket $BUCKET"
  write_env
  STARTING=
  log "ready"
  cat "$DIR/env"
}

alive() { # a process that exited but was not reaped yet (a zombie) is not alive
  [[ -r /proc/$1/stat ]] && [[ $(awk '{print $3}' "/proc/$1/stat" 2>/dev/null) != Z ]]
}

stop() {
  local pidfile pid i
  [[ -f $DIR/ceph.conf ]] || return 0 # nothing of ours there
  # radosgw first (it holds the cluster's clients), then the OSD, the manager and the monitor.
  for name in client.rgw osd.0 mgr.x mon.a; do
    pidfile=$DIR/run/$name.pid
    [[ -f $pidfile ]] || continue
    pid=$(cat "$pidfile")
    # Only a daemon that runs from this dir's conf (a pid file can outlive its process, and pids are reused).
    if tr '\0' ' ' <"/proc/$pid/cmdline" 2>/dev/null | grep -qF -- "$DIR/ceph.conf"; then
      kill "$pid" 2>/dev/null || true
      for ((i = 0; i < 40; i++)); do alive "$pid" || break; sleep 0.25; done
      kill -9 "$pid" 2>/dev/null || true
    fi
  done
  rm -rf "$DIR"
  log "stopped"
}

serve() {
  start
  trap 'stop; exit 0' TERM INT
  local pid
  pid=$(cat "$DIR/run/client.rgw.pid")
  while kill -0 "$pid" 2>/dev/null; do sleep 1 & wait $!; done
  die "radosgw exited (log: $DIR/log/client.rgw.log)"
}

case ${1:-} in
  start) start ;;
  serve) serve ;;
  stop) stop ;;
  env) [[ -f $DIR/env ]] && cat "$DIR/env" || die "no server running in $DIR" ;;
  *)
    echo "usage: $0 start|stop|env|serve" >&2
    exit 2
    ;;
esac
