#!/usr/bin/env python3
"""RUN_DIR/summary.json of scripts/systemd-vm-test, from the guest's RUN_DIR/environment.txt
and checks.txt: ok (STATUS is 0), the VM run's seconds, the environment, the check lines.

  systemd_vm_summary.py RUN_DIR STATUS RUN_SECONDS
"""
import json, os, sys
run_dir, status, run_seconds = sys.argv[1:]
lines = open(os.path.join(run_dir, "environment.txt")).read().splitlines()
env = dict(line.split(" ", 1) for line in lines if " " in line)
checks = open(os.path.join(run_dir, "checks.txt")).read().splitlines()
json.dump({"ok": status == "0", "run_seconds": int(run_seconds), "environment": env,
           "checks": checks}, open(os.path.join(run_dir, "summary.json"), "w"), indent=2)
