#!/usr/bin/env python3
"""The stats.json check of scripts/checks/80-demo.sh: pneumad's --stats-json has every key the
demo's summary reads and more than 1000 cycles.

  demo_stats_check.py STATS_JSON
"""
import json, sys
s = json.load(open(sys.argv[1]))
for key in ("cycles", "overruns", "missed_samples", "e2e_errors", "faults", "wake_latency_us", "exec_time_us", "tracking_error_mm", "realtime"):
    assert key in s, f"stats.json lacks {key}"
assert s["cycles"] > 1000, f"only {s['cycles']} cycles"
print(f"demo check: {s['cycles']} cycles, faults {s['faults'] or 'none'}")
