# shellcheck shell=bash
# shellcheck disable=SC2034  # STACK_* and VM_* are set for the scripts that source this
# The pneuma stack on one machine (emulator, daemon, logger), for scripts/demo and
# scripts/rate-sweep; scripts/soak, in Python, uses scripts/lib/stack.py, which also writes the
# daemon's config and picks free ports for this file. Sourced; works under `set -euo pipefail`.
#
#   stack_bus auto|cannelloni|ADDRESS   the bus: auto = vcan0 when it exists or can be created,
#                                       else cannelloni UDP on loopback with two free ports.
#                                       Sets STACK_BUS_KIND (vcan, cannelloni, given),
#                                       STACK_DAEMON_BUS, STACK_PLANT_BUS and, for cannelloni,
#                                       STACK_PLANT_PORT, STACK_DAEMON_PORT.
#   stack_config DST SECTION.KEY=VALUE...
#                                       daemon/pneumad.example.toml with these keys set (TOML
#                                       literals), written to DST; sets STACK_CONFIG.
#   stack_plant|stack_daemon|stack_logger [--timeout S] OUT ERR ARGS...
#                                       `pneuma-plant serve --bus $STACK_PLANT_BUS ARGS`,
#                                       `pneumad run --config $STACK_CONFIG ARGS`,
#                                       `pneuma-logger record ARGS` in the background, stdout to
#                                       OUT, stderr to ERR (the same file is fine); --timeout:
#                                       under `timeout --kill-after=5 S` (signals reach the
#                                       process through it). Sets STACK_PID.
#   stack_require BINARY...             exit 1 naming the first BINARY missing in $STACK_BIN
#   stack_check_config DST AXIS         stack_config for a check on this machine: the bus of
#                                       stack_bus, shm.axis AXIS and the off-PREEMPT_RT
#                                       tolerances of scripts/demo (20 missed samples, 50
#                                       consecutive overruns, DAQ RPDO deadline 20 periods; a
#                                       rig keeps 3, 10 and 3), so a descheduled loop stays Running
#   stack_stop SIGNAL PID...            signal them, wait up to STACK_STOP_TIMEOUT s (default
#                                       20) for each, then SIGKILL. (Set STACK_PIDS=() once
#                                       everything is stopped, so that the exit trap does not
#                                       signal reused PIDs.)
#   stack_traps                         on exit (Ctrl-C and SIGTERM too: exit 130/143), stop
#                                       every process still running with SIGINT, keeping the
#                                       exit status. Set your own INT/TERM trap after it to say
#                                       something first; end it with `exit N`.
#
# STACK_BIN (default: the repository's target/release) holds the binaries. The processes clean
# up their shm files themselves when they stop on a signal; stack_stop's SIGKILL is the last
# resort and may leave iceoryx2 files behind (/dev/shm/iox2_*, /tmp/iceoryx2).

STACK_LIB=$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)
STACK_ROOT=$(cd "$STACK_LIB/../.." && pwd)
STACK_BIN=${STACK_BIN:-$STACK_ROOT/target/release}
STACK_STOP_TIMEOUT=${STACK_STOP_TIMEOUT:-20}
STACK_PIDS=()
STACK_PID=""

stack_vcan_usable() {
  [ -d /sys/class/net/vcan0 ] && return 0
  modprobe vcan 2>/dev/null || true
  ip link add dev vcan0 type vcan 2>/dev/null && ip link set up vcan0 2>/dev/null && return 0
  return 1
}

stack_bus() {
  local mode=$1 ports
  STACK_PLANT_PORT=""; STACK_DAEMON_PORT=""
  if [ "$mode" = auto ] && stack_vcan_usable; then
    ip link set up vcan0 2>/dev/null || true
    STACK_BUS_KIND=vcan
    STACK_DAEMON_BUS="socketcan:vcan0"; STACK_PLANT_BUS="socketcan:vcan0"
  elif [ "$mode" = auto ] || [ "$mode" = cannelloni ]; then
    ports=$(python3 "$STACK_LIB/stack.py" free-ports 2) || return 1
    STACK_PLANT_PORT=${ports%%$'\n'*}; STACK_DAEMON_PORT=${ports##*$'\n'}
    STACK_BUS_KIND=cannelloni
    STACK_DAEMON_BUS="cannelloni:127.0.0.1:$STACK_DAEMON_PORT:127.0.0.1:$STACK_PLANT_PORT"
    STACK_PLANT_BUS="cannelloni:127.0.0.1:$STACK_PLANT_PORT:127.0.0.1:$STACK_DAEMON_PORT"
  else
    STACK_BUS_KIND=given
    STACK_DAEMON_BUS=$mode; STACK_PLANT_BUS=$mode
  fi
}

stack_config() {
  local dst=$1; shift
  python3 "$STACK_LIB/stack.py" config "$STACK_ROOT/daemon/pneumad.example.toml" "$dst" "$@" || return 1
  STACK_CONFIG=$dst
}

# stack_spawn [--timeout S] OUT ERR CMD...
stack_spawn() {
  local wrap=()
  if [ "$1" = --timeout ]; then wrap=(timeout --kill-after=5 "$2"); shift 2; fi
  local out=$1 err=$2; shift 2
  if [ "$out" = "$err" ]; then
    "${wrap[@]}" "$@" > "$out" 2>&1 &
  else
    "${wrap[@]}" "$@" > "$out" 2> "$err" &
  fi
  STACK_PID=$!
  STACK_PIDS+=("$STACK_PID")
}

stack_plant() {
  local opts=(); if [ "$1" = --timeout ]; then opts=(--timeout "$2"); shift 2; fi
  stack_spawn "${opts[@]}" "$1" "$2" "$STACK_BIN/pneuma-plant" serve --bus "$STACK_PLANT_BUS" "${@:3}"
}
stack_daemon() {
  local opts=(); if [ "$1" = --timeout ]; then opts=(--timeout "$2"); shift 2; fi
  stack_spawn "${opts[@]}" "$1" "$2" "$STACK_BIN/pneumad" run --config "$STACK_CONFIG" "${@:3}"
}
stack_logger() {
  local opts=(); if [ "$1" = --timeout ]; then opts=(--timeout "$2"); shift 2; fi
  stack_spawn "${opts[@]}" "$1" "$2" "$STACK_BIN/pneuma-logger" record "${@:3}"
}

stack_require() {
  local binary
  for binary in "$@"; do
    [ -x "$STACK_BIN/$binary" ] || { echo "missing $STACK_BIN/$binary (cargo build --release --bins)"; exit 1; }
  done
}

stack_check_config() {
  stack_config "$1" bus.address="\"$STACK_DAEMON_BUS\"" shm.axis="\"$2\"" \
    loop.max_missed_samples=20 loop.max_consecutive_overruns=50 bus.daq_rpdo_deadline_periods=20
}

stack_stop() {
  local sig=$1 pid _; shift
  for pid in "$@"; do kill "-$sig" "$pid" 2>/dev/null || true; done
  for pid in "$@"; do
    for _ in $(seq $((STACK_STOP_TIMEOUT * 10))); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
    kill -KILL "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
  done
}

stack_cleanup() {
  local code=$?
  trap - EXIT INT TERM
  [ "${#STACK_PIDS[@]}" -eq 0 ] || stack_stop INT "${STACK_PIDS[@]}"
  exit "$code"
}

stack_traps() {
  trap stack_cleanup EXIT
  trap 'exit 130' INT
  trap 'exit 143' TERM
}
