#!/usr/bin/env bash
# Shared memory end to end with the release binaries: the synthetic daemon publishes 5 s at
# 1 kHz, pneuma-logger records it (every cycle, no gap), python's mcap reader reads it back,
# export and plot work; then the benchmark figures (publish->receive latency, the logger's
# sustained rate) are printed for the record. Only the 1 kHz recording is asserted, not timing.
set -euo pipefail
cd "$(dirname "$0")/../.."
BIN=target/release
for binary in pneuma-logger pneuma-testpub pneuma-logger-bench pneuma-supervisor; do
  [ -x "$BIN/$binary" ] || { echo "missing $BIN/$binary (cargo build --release --bins)"; exit 1; }
done
work=$(mktemp -d)
axis="check$$"
cleanup() { kill "${publisher:-}" "${logger:-}" 2>/dev/null || true; rm -rf "$work"; }
trap cleanup EXIT

"$BIN/pneuma-logger" record --axis "$axis" --out "$work/run.mcap" --duration 6.5 --wait 30 \
  --summary-json "$work/summary.json" > "$work/logger.out" &
logger=$!
"$BIN/pneuma-testpub" --axis "$axis" --duration 5 --armed --wait-for-subscribers 1 > "$work/publisher.json"
publisher=""
wait "$logger"; logger=""
cat "$work/logger.out"

python3 scripts/lib/shm_check.py "$work" "$axis"

"$BIN/pneuma-logger" export "$work/run.mcap" --csv "$work/run.csv"
"$BIN/pneuma-logger" plot "$work/run.mcap" --out "$work/run.png"
[ -s "$work/run.png" ] && [ "$(wc -l < "$work/run.csv")" -gt 4000 ]

echo "--- benchmark (figures for the record; machine load: $(cut -d' ' -f1-3 /proc/loadavg))"
RUST_LOG=error "$BIN/pneuma-logger-bench" latency --samples 3000
RUST_LOG=error "$BIN/pneuma-logger-bench" sink --samples 100000
RUST_LOG=error "$BIN/pneuma-logger-bench" max-rate --rates 1000,10000,100000 --seconds 2
echo "30-shm: ok"
