#!/usr/bin/env bash
# pneuma-plant serve --profile cia401 against an independent CANopen master in Python: the
# PyPI canopen package (scripts/deps/pip.txt) over python-can's cannelloni backend (a TCP
# client of the node's cannelloni TCP server), configured from the node's EDS
# (plant-emulator/pneuma-plant-cia401.eds). Checks SDO (0x1000, 0x1008, every EDS default),
# PDO remapping by SDO, NMT, SYNC -> TPDO1 with a plant at rest, the valve through RPDO1, the
# heartbeat consumer (EMCY 0x8130, output to the error value, pre-operational) and the
# emulator's exit summary. Starts the emulator on a free port and always stops it; exits
# non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PYTHON:-python3}
cargo build --release -p plant-emulator --bin pneuma-plant --quiet
BIN=${CARGO_TARGET_DIR:-target}/release/pneuma-plant
for module in canopen can can_cannelloni; do
  "$PY" -c "import $module" || { echo "45-cia401-python: python module $module missing (scripts/deps/pip.txt)"; exit 1; }
done
PORT=$("$PY" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
SUMMARY=$(mktemp)
RUST_LOG=${RUST_LOG:-warn} "$BIN" serve --profile cia401 --clock realtime --bus "cannelloni-tcp-server:127.0.0.1:$PORT" \
  --duration 120 --summary-json "$SUMMARY" >/dev/null &
EMULATOR=$!
stop_emulator() {
  if kill -0 "$EMULATOR" 2>/dev/null; then
    kill -TERM "$EMULATOR" 2>/dev/null || true
    wait "$EMULATOR" 2>/dev/null || true
  fi
}
trap 'stop_emulator; rm -f "$SUMMARY"' EXIT
set +e
timeout 90 "$PY" plant-emulator/tests/py/cia401_canopen.py "$PORT" plant-emulator/pneuma-plant-cia401.eds 2>&1 \
  | grep -v "CannelloniBus was not properly shut down"
status=${PIPESTATUS[0]}
set -e
stop_emulator
if grep -q '"profile":"cia401"' "$SUMMARY"; then
  echo "PASS emulator exit summary ($(grep -o '"heartbeat_consumer_timeouts":[0-9]*' "$SUMMARY"))"
else
  echo "FAIL emulator exit summary: $(cat "$SUMMARY")"
  status=1
fi
[ "$status" -eq 0 ] || { echo "45-cia401-python: FAILED (status $status)"; exit 1; }
echo "45-cia401-python: ok"
