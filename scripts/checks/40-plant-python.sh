#!/usr/bin/env bash
# pneuma-plant serve against an independent master in Python (plant-emulator): python-can's
# cannelloni backend (a TCP client) connects to the node's cannelloni TCP server; every frame
# is encoded and decoded with cantools from io-drivers/pneuma-daq.dbc, with its own CRC-8.
# Checks boot/NMT, SYNC -> TPDO1/TPDO2 (counter, CRC, values = the plant state within one
# count), RPDO1 applied, the RPDO deadline (EMCY rpdo_timeout, safe-state bit) and the summary.
# Exits non-zero on any failure.
set -euo pipefail
cd "$(dirname "$0")/../.."
PY=${PYTHON:-python3}
cargo build --release -p plant-emulator --bin pneuma-plant --quiet
BIN=${CARGO_TARGET_DIR:-target}/release/pneuma-plant
for module in cantools can can_cannelloni; do
  "$PY" -c "import $module" || { echo "40-plant-python: python module $module missing (scripts/deps/pip.txt)"; exit 1; }
done
set +e
timeout 120 "$PY" plant-emulator/tests/py/plant_master.py "$BIN" io-drivers/pneuma-daq.dbc 2>&1 \
  | grep -v "CannelloniBus was not properly shut down"
status=${PIPESTATUS[0]}
set -e
[ "$status" -eq 0 ] || { echo "40-plant-python: FAILED (status $status)"; exit 1; }
echo "40-plant-python: ok"
