#!/usr/bin/env python3
"""Prints the end-of-run report of scripts/test: every rerun, skip and measured-only check the
tests noted (testkit::report lines in NOTES, tab-separated: KIND, test, attempt, why), the
ignored tests of the workspace (#[ignore = "reason"] in the sources under ROOT), and the SKIPPED
lines of the checks' logs in LOG_DIR.

usage: test_report.py NOTES LOG_DIR ROOT
"""
import collections
import pathlib
import re
import sys


def notes(path):
    rows = []
    try:
        text = pathlib.Path(path).read_text(errors="replace")
    except FileNotFoundError:
        return rows
    for line in text.splitlines():
        fields = line.split("\t")
        if len(fields) == 4:
            rows.append(fields)
    return rows


def ignored_tests(root):
    found = []
    pattern = re.compile(r'#\[ignore(?:\s*=\s*"([^"]*)")?\]')
    for path in sorted(pathlib.Path(root).rglob("*.rs")):
        if "target" in path.parts or "fuzz" in path.parts[:2]:
            continue
        lines = path.read_text(errors="replace").splitlines()
        for index, line in enumerate(lines):
            match = pattern.search(line)
            if not match:
                continue
            name = "?"
            for follow in lines[index + 1 : index + 6]:
                fn = re.search(r"fn\s+(\w+)", follow)
                if fn:
                    name = fn.group(1)
                    break
            found.append((f"{path}:{index + 1}", name, match.group(1) or "no reason given"))
    return found


def check_skips(log_dir):
    found = []
    for log in sorted(pathlib.Path(log_dir).glob("*.log")):
        if log.name.startswith("cargo_test"):
            continue  # the workspace's skips are in NOTES, one line each
        for line in log.read_text(errors="replace").splitlines():
            if line.lstrip().startswith("SKIPPED"):
                found.append((log.stem, line.strip()))
    return found


def main():
    notes_path, log_dir, root = sys.argv[1:4]
    rows = notes(notes_path)
    by_kind = collections.defaultdict(list)
    for kind, test, attempt, why in rows:
        by_kind[kind].append((test, attempt, why))
    reruns = by_kind.get("RERUN", [])
    print(f"reruns: {len(reruns)}")
    for test, attempt, why in reruns:
        print(f"  RERUN {test} ({attempt}): {why}")
    measured = by_kind.get("MEASURED", [])
    print(f"measured, not asserted: {len(measured)}")
    for test, _, why in measured:
        print(f"  MEASURED {test}: {why}")
    skips = by_kind.get("SKIP", [])
    reasons = collections.Counter(why for _, _, why in skips)
    print(f"skipped tests: {len(skips)}")
    for why, count in reasons.most_common():
        names = sorted({test for test, _, w in skips if w == why})
        shown = ", ".join(names[:6]) + (f", ... ({len(names) - 6} more)" if len(names) > 6 else "")
        print(f"  SKIP x{count}: {why}: {shown}")
    ignored = ignored_tests(root)
    print(f"ignored tests (#[ignore]): {len(ignored)}")
    for place, name, why in ignored:
        print(f"  IGNORED {name} ({place}): {why}")
    skipped_checks = check_skips(log_dir)
    print(f"SKIPPED lines in the checks: {len(skipped_checks)}")
    for check, line in skipped_checks:
        print(f"  {check}: {line}")


if __name__ == "__main__":
    main()
