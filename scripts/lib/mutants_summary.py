#!/usr/bin/env python3
"""The summary of a scripts/mutants run, as Markdown on stdout.

usage: mutants_summary.py OUT_DIR EXPLAINED_FILE GROUP...

Reads OUT_DIR/GROUP/mutants.out/{caught,missed,timeout,unviable}.txt (cargo-mutants' outcome
lists, one mutant per line: "file:line:col: replace ... with ..."). A viable mutant is one that
built; it is caught when a test failed (or hung past the timeout: a mutant that never ends is
detected too). The score is caught / viable over all groups. Every missed mutant must be
explained in EXPLAINED_FILE: lines "MUTANT | REASON", MUTANT without its line:col, so an
explanation survives edits elsewhere in the file. Exit 1 when the score is below 90 % or a
survivor has no explanation.
"""
import pathlib
import re
import sys

THRESHOLD = 0.90


def read_list(path: pathlib.Path):
    if not path.is_file():
        return []
    return [line.strip() for line in path.read_text().splitlines() if line.strip()]


def without_position(mutant: str) -> str:
    return re.sub(r"^([^:]+):\d+:\d+: ", r"\1: ", mutant)


def main():
    out, explained_path, groups = pathlib.Path(sys.argv[1]), pathlib.Path(sys.argv[2]), sys.argv[3:]
    explained = {}
    if explained_path.is_file():
        for line in explained_path.read_text().splitlines():
            if line.strip() and not line.startswith("#") and " | " in line:
                mutant, reason = line.split(" | ", 1)
                explained[mutant.strip()] = reason.strip()
    rows, survivors = [], []
    totals = dict(caught=0, missed=0, timeout=0, unviable=0)
    for group in groups:
        base = out / group / "mutants.out"
        counts = {kind: read_list(base / f"{kind}.txt") for kind in totals}
        for kind in totals:
            totals[kind] += len(counts[kind])
        viable = len(counts["caught"]) + len(counts["missed"]) + len(counts["timeout"])
        detected = len(counts["caught"]) + len(counts["timeout"])
        score = f"{100 * detected / viable:.1f} %" if viable else "-"
        rows.append(f"| {group} | {len(counts['caught'])} | {len(counts['missed'])} | "
                    f"{len(counts['timeout'])} | {len(counts['unviable'])} | {score} |")
        for mutant in counts["missed"]:
            key = without_position(mutant)
            survivors.append((group, mutant, explained.get(key)))
    viable = totals["caught"] + totals["missed"] + totals["timeout"]
    detected = totals["caught"] + totals["timeout"]
    score = detected / viable if viable else 0.0
    print("| group | caught | missed | timeout | unviable | score |")
    print("|---|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"| **all** | {totals['caught']} | {totals['missed']} | {totals['timeout']} | "
          f"{totals['unviable']} | **{100 * score:.1f} %** |")
    print()
    unexplained = [s for s in survivors if s[2] is None]
    if survivors:
        print("Survivors:")
        print()
        for group, mutant, reason in survivors:
            print(f"- `{mutant}` ({group}): {reason or 'NOT EXPLAINED'}")
        print()
    verdict_ok = score >= THRESHOLD and not unexplained
    print(f"score {100 * score:.1f} % of {viable} viable mutants (threshold {100 * THRESHOLD:.0f} %), "
          f"{len(survivors)} survivors, {len(unexplained)} not explained: "
          f"{'ok' if verdict_ok else 'FAILED'}")
    return 0 if verdict_ok else 1


if __name__ == "__main__":
    sys.exit(main())
