#!/usr/bin/env python3
"""The assertions of scripts/checks/30-shm.sh: WORK/publisher.json (pneuma-testpub), the logger's
WORK/summary.json and what logger/tests/read_mcap.py reads back from WORK/run.mcap agree on
every cycle of AXIS, with no gap and nothing discarded. Run from the repository root.

  shm_check.py WORK AXIS
"""
import json, subprocess, sys
work, axis = sys.argv[1], sys.argv[2]
published = json.load(open(f"{work}/publisher.json"))
summary = json.load(open(f"{work}/summary.json"))
read = json.loads(subprocess.check_output(
    [sys.executable, "logger/tests/read_mcap.py", f"{work}/run.mcap", axis]))
cycles = published["cycles"]
state = f"/pneuma/{axis}/state"
problems = []
if summary["samples"] != cycles: problems.append(f"logger has {summary['samples']} of {cycles} samples")
if summary["gaps"]["gaps"] != 0: problems.append(f"{summary['gaps']['gaps']} gaps")
if read["counts"].get(state) != cycles: problems.append(f"python reads {read['counts'].get(state)} samples")
if read["state_gaps"] != 0 or read["state_first_cycle"] != 0: problems.append("python sees gaps")
if published["state_discarded"] != 0: problems.append(f"{published['state_discarded']} discarded")
print(f"30-shm: {cycles} cycles published, {summary['samples']} recorded, python read {read['counts'].get(state)}; "
      f"latency via the logger p50 {summary['latency_p50_us']} us p99 {summary['latency_p99_us']} us")
if problems:
    print("30-shm FAILED: " + "; ".join(problems)); sys.exit(1)
