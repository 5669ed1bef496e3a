#!/usr/bin/env python3
"""The test binaries in cargo's JSON messages (cargo test --no-run --message-format=json), one a
line: NAME <TAB> EXECUTABLE <TAB> PACKAGE DIR, NAME = <package dir name>-<kinds>-<target>.
Used by scripts/vcan-suite.

  cargo_test_binaries.py MESSAGES_FILE > binaries.tsv
"""
import json, os, sys
seen = set()
for line in open(sys.argv[1]):
    try:
        message = json.loads(line)
    except ValueError:
        continue
    if message.get("reason") != "compiler-artifact" or not message.get("profile", {}).get("test"):
        continue
    exe = message.get("executable")
    if not exe or exe in seen:
        continue
    seen.add(exe)
    target = message["target"]
    package = os.path.dirname(message["manifest_path"])
    name = "%s-%s-%s" % (os.path.basename(package), "-".join(target["kind"]), target["name"])
    print("%s\t%s\t%s" % (name, exe, package))
