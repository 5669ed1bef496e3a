#!/usr/bin/env bash
# scripts/demo on this machine, with the pneuma profile and then with --profile cia401:
# completes, exits 0, prints the summary, writes its files, and leaves no process and no shm
# file behind (iceoryx2's /dev/shm/iox2_* and /tmp/iceoryx2 entries compared before and after;
# run it when no other pneuma process runs).
set -euo pipefail
cd "$(dirname "$0")/../.."
out=$(mktemp -d); trap 'rm -rf "$out"' EXIT
shm_list() { { ls /dev/shm 2>/dev/null | grep '^iox2_' || true; find /tmp/iceoryx2 -mindepth 1 2>/dev/null || true; } | sort; }
before=$(shm_list)
scripts/demo --no-build --duration "${DEMO_SECONDS:-10}" --out "$out/run" | tee "$out/demo.log"
for f in stats.json run.mcap run.png pneumad.log plant.log logger.log; do
  [ -s "$out/run/$f" ] || { echo "demo check: $f missing or empty"; exit 1; }
done
grep -q 'pneuma demo summary' "$out/demo.log" || { echo "demo check: no summary printed"; exit 1; }
grep -q 'tracking error after 2 s' "$out/demo.log" || { echo "demo check: summary lacks the tracking error"; exit 1; }
python3 scripts/lib/demo_stats_check.py "$out/run/stats.json"
echo "--- pneumad replay of the demo's log: bit-identical over every recorded cycle (docs/replay.md)"
target/release/pneumad replay "$out/run/run.mcap" --out "$out/run/replay" --require-identical > "$out/replay.json"
python3 - "$out/replay.json" "$out/run/logger-summary.json" <<'PY'
import json, sys
replay = json.load(open(sys.argv[1]))
logger = json.load(open(sys.argv[2]))
recorded = logger["samples"]
print(f"replay: {replay['cycles']} of {recorded} recorded cycles, bit_identical {replay['bit_identical']}, "
      f"from the keyframe of cycle {replay['keyframe_cycle']}, in {replay['replay_wall_s']:.3f} s")
assert replay["bit_identical"], replay
assert replay["cycles"] == recorded, f"replayed {replay['cycles']} of {recorded} recorded cycles"
PY
target/release/pneumad replay "$out/run/run.mcap" --out "$out/run/whatif" --closed-loop > "$out/whatif.json"
python3 -c "import json,sys; s=json.load(open(sys.argv[1])); print(f\"closed-loop what-if (simulation): max |y_sim - y_rec| {s['max_abs_y_diff_m']*1e3:.2f} mm, rms {s['rms_y_diff_m']*1e3:.3f} mm over {s['running_cycles']} Running cycles\"); assert s['kind'] == 'simulation' and s['running_cycles'] > 0" "$out/whatif.json"
echo "--- scripts/demo --profile cia401 (the emulator as a CiA 401 module, set up over SDO)"
scripts/demo --no-build --profile cia401 --duration "${DEMO_CIA401_SECONDS:-6}" --out "$out/cia401" \
  | tee "$out/demo-cia401.log"
for f in stats.json run.mcap pneumad.log plant.log; do
  [ -s "$out/cia401/$f" ] || { echo "demo check (cia401): $f missing or empty"; exit 1; }
done
grep -q 'tracking error after 2 s' "$out/demo-cia401.log" || { echo "demo check (cia401): no summary"; exit 1; }
grep -q 'CiA 401: device type checked' "$out/cia401/pneumad.log" \
  || { echo "demo check (cia401): the daemon's log does not show the CiA 401 start-up"; exit 1; }
sleep 0.5
left=$(pgrep -af "$out/" || true)
[ -z "$left" ] || { echo "demo check: processes left behind:"; echo "$left"; exit 1; }
after=$(shm_list)
new=$(comm -13 <(echo "$before") <(echo "$after") | grep -v '^$' || true)
[ -z "$new" ] || { echo "demo check: shm files left behind:"; echo "$new"; exit 1; }
echo "demo check: ok (no process, no shm file left)"
