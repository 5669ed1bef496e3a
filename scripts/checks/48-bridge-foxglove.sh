#!/usr/bin/env bash
# pneuma-bridge's Foxglove live view against a client nobody here wrote (PyPI `websockets`,
# scripts/lib/foxglove_check.py): during a run of the realtime plant emulator and
# `pneumad run --arm`, the client reads serverInfo and advertise (the MCAP log's topics and
# schemas), decodes >= 150 state messages in one second (y, y_d, u) while a second client that
# has stopped reading stays subscribed (its backlog drops its own messages), and sets the kp parameter
# in range (accepted, the daemon's next diagnostics carry it) and out of range (rejected with
# the reason, nothing changed). About 30 s. STACK_BIN (default target/release) holds the
# binaries.
set -euo pipefail
cd "$(dirname "$0")/../.."
# shellcheck source=../lib/stack.sh
. scripts/lib/stack.sh
stack_require pneumad pneuma-plant pneuma-bridge
python3 -c 'import websockets' || { echo "missing PyPI websockets (scripts/install-deps)"; exit 1; }
work=$(mktemp -d)
axis="fox$$"
finish() {
  local code=$?
  trap - EXIT INT TERM
  [ "${#STACK_PIDS[@]}" -eq 0 ] || stack_stop INT "${STACK_PIDS[@]}"
  if [ "$code" -ne 0 ]; then
    for log in bridge pneumad plant; do
      [ -f "$work/$log.log" ] && { echo "--- $log.log (last 20 lines)"; tail -n 20 "$work/$log.log"; }
    done
  fi
  rm -rf "$work"
  exit "$code"
}
trap finish EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

stack_bus auto
stack_check_config "$work/pneumad.toml" "$axis"
export RUST_LOG=${RUST_LOG:-info}
stack_plant "$work/plant.log" "$work/plant.log" --clock realtime --seed 1 --rpdo-deadline-periods 20
# port 0: a free one, printed by the bridge
stack_spawn "$work/bridge.out" "$work/bridge.log" "$STACK_BIN/pneuma-bridge" --axis "$axis" \
  --foxglove-listen 127.0.0.1:0 --listen 127.0.0.1:0 --wait 30
bridge=$STACK_PID
stack_daemon --timeout 60 "$work/pneumad.log" "$work/pneumad.log" --arm --duration 30
daemon=$STACK_PID

url=""
for _ in $(seq 300); do
  url=$(grep -o 'ws://[0-9.]*:[0-9]*' "$work/bridge.out" 2>/dev/null | head -n 1 || true)
  [ -n "$url" ] && break
  kill -0 "$bridge" 2>/dev/null || { echo "pneuma-bridge exited"; exit 1; }
  sleep 0.1
done
[ -n "$url" ] || { echo "pneuma-bridge did not print its URL within 30 s"; exit 1; }
echo "bridge: $url (axis $axis, bus $STACK_BUS_KIND)"

timeout 45 python3 scripts/lib/foxglove_check.py --url "$url" --axis "$axis" --json "$work/figures.json"

stack_stop INT "$daemon" "$bridge"
cat "$work/bridge.out"
grep -q 'parameter writes 2' "$work/bridge.out" || { echo "the bridge did not count the two writes"; exit 1; }
echo "48-bridge-foxglove: ok"
