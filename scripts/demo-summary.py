#!/usr/bin/env python3
"""Summary of one scripts/demo run folder: tracking error, Q_hat convergence, wake-up latency
vs the period, overruns, frames and faults. Reads stats.json (pneumad --stats-json),
plant-summary.json (pneuma-plant serve --summary-json), logger-summary.json and run.csv
(pneuma-logger export). Usage: demo-summary.py RUN_DIR"""
import csv
import json
import os
import sys

# The reference valve's true flow maxima (docs/model.md#reference-plant), kg/s: [Q1^1 Q1^2 Q2^1 Q2^2]
TRUE_Q = [0.0110, 0.0125, 0.0105, 0.0120]


def load(path):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return None


def q_hat_convergence(csv_path, tolerance):
    """Seconds after the first armed sample until every |Q_hat - Q|/Q stays <= tolerance,
    and the final relative errors; None where the log has no data."""
    try:
        with open(csv_path) as f:
            rows = list(csv.DictReader(f))
    except OSError:
        return None, None
    rows = [r for r in rows if r.get("adaptation_on") in ("1", "true", "True")] or rows
    if not rows:
        return None, None
    t0 = float(rows[0]["t_s"])
    settled_at = None
    final = None
    for r in rows:
        errs = [abs(float(r[f"q_hat_{i}"]) - TRUE_Q[i]) / TRUE_Q[i] for i in range(4)]
        final = errs
        if max(errs) <= tolerance:
            if settled_at is None:
                settled_at = float(r["t_s"]) - t0
        else:
            settled_at = None
    return settled_at, final


def valve_total_variation(csv_path):
    """(sum of |u_k - u_(k-1)| over the samples after 2 s, the seconds it covers), as
    summary.json's u_total_variation; None where the log has no data."""
    try:
        with open(csv_path) as f:
            rows = list(csv.DictReader(f))
    except OSError:
        return None
    rows = [r for r in rows if "u" in r and float(r["t_s"]) >= 2.0]
    if len(rows) < 2:
        return None
    total = sum(abs(float(b["u"]) - float(a["u"])) for a, b in zip(rows, rows[1:]))
    return total, float(rows[-1]["t_s"]) - float(rows[0]["t_s"])


def main():
    run = sys.argv[1]
    stats = load(os.path.join(run, "stats.json"))
    plant = load(os.path.join(run, "plant-summary.json"))
    logger = load(os.path.join(run, "logger-summary.json"))
    print("=" * 72)
    print(f"pneuma demo summary: {run}")
    if stats is None:
        print("  no stats.json: the daemon did not finish (see pneumad.log)")
        return 1
    period_us = None
    try:
        import tomllib

        with open(os.path.join(run, "pneumad.toml"), "rb") as f:
            period_us = tomllib.load(f)["loop"]["period_us"]
    except Exception:
        pass
    te = stats.get("tracking_error_mm", {})
    faults = stats.get("faults") or []
    first_fault_s = faults[0].get("time_s") if faults else None
    if first_fault_s is not None and first_fault_s < 2.0:
        print(f"  tracking error after 2 s: none (the loop faulted at {first_fault_s:.2f} s; "
              f"the figures cover Running only), rms {te.get('rms', float('nan')):.2f} mm")
    else:
        print(f"  tracking error after 2 s: max {te.get('max_after_2s', float('nan')):.2f} mm, "
              f"rms {te.get('rms', float('nan')):.2f} mm")
    tv = valve_total_variation(os.path.join(run, "run.csv"))
    if tv is not None:
        print(f"  valve activity: u total variation after 2 s {tv[0]:.1f} over {tv[1]:.1f} s "
              f"({tv[0] / max(tv[1], 1e-9):.2f} per s)")
    settle5, final = q_hat_convergence(os.path.join(run, "run.csv"), 0.05)
    settle1, _ = q_hat_convergence(os.path.join(run, "run.csv"), 0.01)
    if final is not None:
        fmt = lambda s: "never" if s is None else f"{s * 1000:.0f} ms"
        print(f"  Q_hat (from 50 % under): all within 5 % after {fmt(settle5)}, within 1 % after "
              f"{fmt(settle1)}; final errors " + ", ".join(f"{e * 100:.1f} %" for e in final))
    wl = stats.get("wake_latency_us", {})
    ratio = ""
    if period_us:
        ratio = (f" ({wl.get('p99', 0) / period_us * 100:.1f} % / "
                 f"{wl.get('max', 0) / period_us * 100:.1f} % of the {period_us} us period)")
    print(f"  wake-up latency: p99 {wl.get('p99')} us, max {wl.get('max')} us{ratio}")
    ex = stats.get("exec_time_us", {})
    print(f"  cycle execution time: p50 {ex.get('p50')} us, p99 {ex.get('p99')} us, max {ex.get('max')} us")
    print(f"  cycles {stats.get('cycles')}, overruns {stats.get('overruns')}, missed samples "
          f"{stats.get('missed_samples')}, E2E errors {stats.get('e2e_errors')}, "
          f"real-time priority: {'yes' if stats.get('realtime') else 'NO (normal priority)'}")
    faults = stats.get("faults") or []
    print(f"  faults: {', '.join(map(str, faults)) if faults else 'none'}")
    if plant:
        frames = {k: v for k, v in plant.items() if "frame" in k or k.endswith("_in") or k.endswith("_out")}
        print("  emulator: " + ", ".join(f"{k} {v}" for k, v in sorted(frames.items()) if not isinstance(v, (dict, list))))
    if logger:
        gaps = logger.get("gaps", {})
        print(f"  logger: {logger.get('samples')} samples, {gaps.get('missing_cycles', '?')} missing "
              f"cycles in {gaps.get('gaps', '?')} gaps, {logger.get('bytes')} bytes")
    print("=" * 72)
    return 0


if __name__ == "__main__":
    sys.exit(main())
