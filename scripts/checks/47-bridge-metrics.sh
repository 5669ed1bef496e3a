#!/usr/bin/env bash
# pneuma-bridge's /metrics against the real stack, read by an independent client: the plant
# emulator (realtime clock) + pneumad (armed, 8 s) + pneuma-bridge on a free loopback port.
# Python scrapes /metrics during the run and after the daemon's exit and parses it with PyPI
# prometheus_client's text parser (scripts/lib/bridge_metrics_check.py): every family present,
# histogram buckets cumulative, _count = +Inf; at the end the counters equal the daemon's
# --stats-json. Then SIGINT stops the bridge with exit 0.
set -euo pipefail
cd "$(dirname "$0")/../.."
. scripts/lib/stack.sh
stack_require pneumad pneuma-plant pneuma-bridge
python3 -c 'import prometheus_client' || { echo "prometheus_client missing (scripts/install-deps)"; exit 1; }
run=$(mktemp -d)
axis="bridge$$"
cleanup() {
  local code=$?
  trap - EXIT
  [ "${#STACK_PIDS[@]}" -eq 0 ] || stack_stop INT "${STACK_PIDS[@]}"
  rm -rf "$run"
  exit "$code"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

stack_bus auto
stack_check_config "$run/pneumad.toml" "$axis"
port=$(python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
url="http://127.0.0.1:$port/metrics"

stack_spawn "$run/bridge.log" "$run/bridge.log" "$STACK_BIN/pneuma-bridge" --axis "$axis" \
  --listen "127.0.0.1:$port" --no-foxglove --wait 30
bridge_pid=$STACK_PID
stack_plant --timeout 60 "$run/plant.log" "$run/plant.log" --clock realtime --seed 1 --rpdo-deadline-periods 20
plant_pid=$STACK_PID
stack_daemon --timeout 60 "$run/pneumad.log" "$run/pneumad.log" --arm --duration 8 \
  --stats-json "$run/stats.json" --timing-json "$run/timing.json"
daemon_pid=$STACK_PID

show_logs() { for f in bridge pneumad plant; do echo "--- $f.log"; tail -n 20 "$run/$f.log"; done; }
sleep 4
python3 scripts/lib/bridge_metrics_check.py during "$url" "$axis" || { show_logs; exit 1; }
daemon_status=0; wait "$daemon_pid" || daemon_status=$?
[ "$daemon_status" -eq 0 ] || { echo "pneumad exited with $daemon_status"; show_logs; exit 1; }
# the bridge detaches 1 s after the last sample (DAEMON_GONE_AFTER) with the final record
for _ in $(seq 50); do
  detached=$(python3 -c "import urllib.request,sys; t=urllib.request.urlopen(sys.argv[1], timeout=5).read().decode(); print(int('pneuma_bridge_daemon_connected{axis=\"$axis\"} 0' in t))" "$url")
  [ "$detached" = 1 ] && break
  sleep 0.1
done
python3 scripts/lib/bridge_metrics_check.py final "$url" "$axis" "$run/stats.json" "$run/timing.json" \
  || { show_logs; exit 1; }
stack_stop INT "$plant_pid"
kill -INT "$bridge_pid"
bridge_status=0; wait "$bridge_pid" || bridge_status=$?
STACK_PIDS=()
[ "$bridge_status" -eq 0 ] || { echo "pneuma-bridge exited with $bridge_status on SIGINT"; show_logs; exit 1; }
echo "47-bridge-metrics: ok"
