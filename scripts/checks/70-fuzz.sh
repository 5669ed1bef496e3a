#!/usr/bin/env bash
# Fuzzing (docs/fuzzing.md): builds the cargo-fuzz targets of fuzz/ (libFuzzer) and runs each one for a
# bounded time from its seed corpus (fuzz/corpus/<target>, read only: new inputs go to a scratch
# directory). Fails on any crash: a panic, a failed property assertion, a timeout or running out
# of memory. Prints one line of figures per target. See docs/fuzzing.md.
#
#   FUZZ_SECONDS=N     seconds per target (default 20)
#   FUZZ_TARGETS="a b" only these targets (default: all, from `cargo fuzz list`)
#   FUZZ_SANITIZER=s   cargo-fuzz sanitizer (default none: the code is safe Rust, and the build
#                      and the runs are about twice as fast; "address" for AddressSanitizer)
#   QUICK=1            skip (scripts/test --quick)
#
# cargo-fuzz needs nightly flags; this machine has stable Rust, so RUSTC_BOOTSTRAP=1 lets stable
# accept them. Artifacts: fuzz/target (build), fuzz/artifacts/<target>/crash-* (reproducers).
set -euo pipefail
cd "$(dirname "$0")/../.."

if [ "${QUICK:-0}" = 1 ]; then
  echo "70-fuzz: SKIPPED (QUICK=1)"
  exit 0
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "70-fuzz: cargo-fuzz is missing (scripts/deps/cargo.txt; scripts/install-deps installs it)"
  exit 1
fi

export RUSTC_BOOTSTRAP=1
seconds=${FUZZ_SECONDS:-20}
sanitizer=${FUZZ_SANITIZER:-none}
targets=${FUZZ_TARGETS:-$(cargo fuzz list)}

echo "--- building the fuzz targets (sanitizer: $sanitizer)"
t0=$SECONDS
cargo fuzz build -s "$sanitizer" 2>&1 | grep -E "^(error|warning: unused)|Finished" || true
[ "${PIPESTATUS[0]}" -eq 0 ] || { echo "70-fuzz: building the fuzz targets FAILED"; exit 1; }
echo "built in $((SECONDS - t0)) s"

scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
status=0
printf '%-24s %6s %12s %9s %7s %7s %8s %s\n' target seconds executions exec/s cov ft corpus result
for target in $targets; do
  seeds=fuzz/corpus/$target
  [ -d "$seeds" ] || { echo "70-fuzz: no seed corpus $seeds"; status=1; continue; }
  mkdir -p "$scratch/$target"
  dict=()
  case "$target" in *_config) dict=(-dict=fuzz/dict/config.dict) ;; esac
  log=$scratch/$target.log
  set +e
  cargo fuzz run -s "$sanitizer" "$target" "$scratch/$target" "$seeds" -- \
    -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -print_final_stats=1 \
    "${dict[@]}" >"$log" 2>&1
  rc=$?
  set -e
  executions=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  last=$(grep -E '^#[0-9]+.*cov: ' "$log" | tail -1 || true)
  cov=$(sed -n 's/.* cov: \([0-9]*\).*/\1/p' <<<"$last")
  ft=$(sed -n 's/.* ft: \([0-9]*\).*/\1/p' <<<"$last")
  corpus=$(sed -n 's/.* corp: \([0-9]*\)\/.*/\1/p' <<<"$last")
  result=ok
  [ "$rc" -eq 0 ] || { result="CRASH (exit $rc)"; status=1; }
  printf '%-24s %6s %12s %9s %7s %7s %8s %s\n' "$target" "$seconds" "${executions:--}" \
    "${rate:--}" "${cov:--}" "${ft:--}" "${corpus:--}" "$result"
  if [ "$rc" -ne 0 ]; then
    echo "----- $target: the failure"
    grep -A3 -E "panicked at|ERROR: libFuzzer|==ERROR" "$log" | head -20 || true
    echo "----- $target: the end of libFuzzer's output"
    grep -v -E '^#[0-9]+|^ +(at |[0-9]+: )' "$log" | tail -25
    echo "----- reproduce: RUSTC_BOOTSTRAP=1 cargo fuzz run -s $sanitizer $target fuzz/artifacts/$target/<crash file>"
  fi
done
[ "$status" -eq 0 ] && echo "70-fuzz: no crash" || echo "70-fuzz: FAILED"
exit $status
