#!/usr/bin/env bash
# pneuma-plant offline (plant-emulator), the release binary as a user runs it:
#  - 10 s of `sine:0.3,1.0` with the default integrator (dopri5) and `--reference` (RK4 at
#    10 us in the same process): the CSV has the header and one row per millisecond, stays
#    physical (0 <= y <= L, atm <= p <= supply), stays within 1e-4 of the reference, and stdout
#    ends with the JSON summary; both realtime factors are printed (figures, not pass/fail:
#    timing depends on the machine's load; `cargo bench -p plant-emulator` measures them);
#  - the same with the ISO 6358 valve;
#  - a bad SPEC and a bad config exit with code 2 and name the problem.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build --release -p plant-emulator --bin pneuma-plant --quiet
BIN=${CARGO_TARGET_DIR:-target}/release/pneuma-plant
PY=${PYTHON:-python3}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

printf '[valve]\nkind = "iso6358"\n' > "$work/iso.toml"
for valve in polynomial iso6358; do
  config=()
  [ "$valve" = iso6358 ] && config=(--config "$work/iso.toml")
  "$BIN" offline --command sine:0.3,1.0 --duration 10 --reference "${config[@]}" --csv "$work/$valve.csv" \
    > "$work/$valve.json" 2> "$work/$valve.log"
  "$PY" - "$work/$valve.csv" "$work/$valve.json" "$valve" <<'PYEOF'
import csv, json, sys
rows = list(csv.reader(open(sys.argv[1])))
summary = json.loads(open(sys.argv[2]).read().splitlines()[-1])
assert rows[0] == "t,u,y,v,p1,p2,z,friction,q1,q2".split(","), rows[0]
data = [[float(x) for x in r] for r in rows[1:]]
assert len(data) == 10001 and summary["rows"] == 10001, (len(data), summary["rows"])
reference = summary["reference"]
assert reference["steps"] == 1_000_000, reference["steps"]
assert summary["integrator"] == "dopri5" and summary["steps"] < 100_000, summary["steps"]
assert reference["max_position_error_of_stroke"] <= 1e-4, reference
assert reference["max_pressure_error_of_range"] <= 1e-4, reference
assert all(0.0 <= r[2] <= 1.0 for r in data), "position left [0, L]"
assert all(1.0e5 < r[4] <= 7.0e5 and 1.0e5 < r[5] <= 7.0e5 for r in data), "pressure out of range"
assert max(abs(r[3]) for r in data) > 0.3, "the piston hardly moved"
print(f"{sys.argv[3]}: 10 s simulated in {summary['wall_s']:.3f} s wall, "
      f"realtime_factor {summary['realtime_factor']:.0f} (rk4 at 10 us: "
      f"{reference['realtime_factor']:.0f}, speed-up {reference['speedup']:.1f}), y in "
      f"[{summary['position_min_m']:.3f}, {summary['position_max_m']:.3f}] m")
PYEOF
done

expect_2() { # needle, args...
  local needle=$1; shift
  set +e
  "$BIN" offline --csv "$work/bad.csv" "$@" > /dev/null 2> "$work/bad.log"
  local code=$?
  set -e
  if [ "$code" -ne 2 ] || ! grep -q -- "$needle" "$work/bad.log"; then
    echo "expected exit 2 naming '$needle' for: $*; got $code: $(cat "$work/bad.log")"
    exit 1
  fi
}
printf '[cylinder]\nmass_kg = -1.0\n' > "$work/bad.toml"
expect_2 "outside \[-1, 1\]" --command const:3 --duration 1
expect_2 "cylinder.mass_kg" --command const:0.1 --duration 1 --config "$work/bad.toml"
echo "30-plant-offline: ok"
