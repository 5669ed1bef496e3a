#!/usr/bin/env python3
"""How many distinct PIDs logged READY=1, from `journalctl -o json` on stdin (journalctl gives a
message with control characters, e.g. ANSI colours, as a list of byte values). Used in
scripts/systemd-vm-test's guest.

  journalctl -b -u pneumad -o json --no-pager | journal_ready_pids.py
"""
import json, sys
def text(m):
    return bytes(m).decode(errors="replace") if isinstance(m, list) else str(m or "")
print(len({e.get("_PID") for e in map(json.loads, sys.stdin) if "READY=1" in text(e.get("MESSAGE"))}))
