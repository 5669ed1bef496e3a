#!/usr/bin/env python3
"""The lines scripts/vcan-suite prints from the guest's `pneuma-latency --compare-cyclictest`
JSON: settings, pneuma's and cyclictest's latency figures (us) and their ratios.

  latency_summary.py LATENCY_JSON
"""
import json, sys
result = json.load(open(sys.argv[1]))
s = result["settings"]
print("  latency in the %s (printed, not asserted): -p %d -i %d -l %d, us" % (
    "guest", s["priority"], s["interval_us"], s["loops"]))
for tool in ("pneuma", "cyclictest"):
    l = result[tool]["latency_us"]
    print("    %-10s min %7.1f avg %7.1f p50 %5d p99 %5d p999 %5d max %8.1f overflows %d" % (
        tool, l["min_us"], l["avg_us"], l["p50_us"], l["p99_us"], l["p999_us"], l["max_us"], l["overflows"]))
print("    ratios pneuma/cyclictest: p99 %.2f, max %.2f" % (result["ratios"]["p99"], result["ratios"]["max"]))
