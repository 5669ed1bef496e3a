#!/usr/bin/env python3
"""RUN_DIR/results.json of scripts/vcan-suite, from RUN_DIR/summary.txt, failures.txt and
latency.json: mode, ok (STATUS is 0), run and boot seconds (BOOT: a number or null), test and
check counts, failures, the latency figures.

  vcan_results.py RUN_DIR MODE STATUS RUN_SECONDS BOOT_SECONDS|null
"""
import json, os, sys
run_dir, mode, status, run_seconds, boot = sys.argv[1:]
summary = dict(line.split(" ", 1) for line in open(os.path.join(run_dir, "summary.txt")).read().splitlines())
failures = open(os.path.join(run_dir, "failures.txt")).read().splitlines()
latency_path = os.path.join(run_dir, "latency.json")
try:
    latency = json.load(open(latency_path))
except (OSError, ValueError):
    latency = None
json.dump({
    "mode": mode,
    "ok": status == "0",
    "run_seconds": int(run_seconds),
    "boot_seconds": None if boot == "null" else float(boot),
    "test_binaries": int(summary["binaries"]),
    "passed": int(summary["passed"]),
    "failed": int(summary["failed"]),
    "skipped": int(summary["skipped"]),
    "checks_passed": int(summary["checks_passed"]),
    "checks_failed": int(summary["checks_failed"]),
    "failures": failures,
    "latency": latency,
}, open(os.path.join(run_dir, "results.json"), "w"), indent=2)
