#!/usr/bin/env python3
"""The table and DIR/sweep.json of scripts/rate-sweep: one row per control period from
DIR/<period>/{stats,timing}.json (pneumad --stats-json, --timing-json) and
DIR/<period>/memory-{pneumad,plant}.json (scripts/proc-mem --json); a period is sustained
when its run had no overruns, no missed samples and no fault.

  rate_sweep_report.py DIR "PERIOD_US..."
"""
import json, os, sys
out, periods = sys.argv[1], sys.argv[2].split()
rows = []
print("%8s %8s %9s %8s %7s %6s %9s %9s %9s %9s %s" % (
    "period", "rate Hz", "cycles", "overruns", "missed", "e2e", "wake p99", "wake max",
    "S->R p99", "exec p99", "faults / final state"))
for period in periods:
    d = os.path.join(out, period)
    try:
        stats = json.load(open(os.path.join(d, "stats.json")))
        timing = json.load(open(os.path.join(d, "timing.json")))
    except (OSError, ValueError) as e:
        print("%8s  no result (%s; see %s/pneumad.log)" % (period, e, d))
        rows.append({"period_us": int(period), "error": str(e)})
        continue
    memory = {}
    for who in ("pneumad", "plant"):
        try:
            m = json.load(open(os.path.join(d, "memory-%s.json" % who)))
            memory[who] = m["status_kib"]
        except (OSError, ValueError, KeyError):
            pass
    faults = [f["fault"] for f in stats["faults"]]
    sustained = stats["overruns"] == 0 and stats["missed_samples"] == 0 and not faults
    row = {
        "period_us": int(period), "rate_hz": 1e6 / int(period), "cycles": stats["cycles"],
        "overruns": stats["overruns"], "missed_samples": stats["missed_samples"],
        "e2e_errors": stats["e2e_errors"], "faults": faults,
        "final_state": timing.get("final_state"), "realtime": stats["realtime"],
        "wake_latency_us": stats["wake_latency_us"], "exec_time_us": stats["exec_time_us"],
        "sync_to_rpdo_us": timing["sync_to_command_us"], "memory_kib": memory,
        "sustained": sustained,
    }
    rows.append(row)
    print("%8s %8.0f %9d %8d %7d %6d %9.0f %9.0f %9.0f %9.0f %s%s" % (
        period, row["rate_hz"], row["cycles"], row["overruns"], row["missed_samples"],
        row["e2e_errors"], stats["wake_latency_us"]["p99"], stats["wake_latency_us"]["max"],
        timing["sync_to_command_us"]["p99_us"], stats["exec_time_us"]["p99"],
        ",".join(faults) or "-", " / " + str(row["final_state"])))
json.dump(rows, open(os.path.join(out, "sweep.json"), "w"), indent=2)
ok = [r["period_us"] for r in rows if r.get("sustained")]
print("sustained without overruns, missed samples or faults: %s" % (
    ", ".join("%d us" % p for p in ok) if ok else "none"))
print("results: %s/sweep.json" % out)
