#!/usr/bin/env python3
"""The independent client of scripts/checks/47-bridge-metrics.sh: scrapes pneuma-bridge's
/metrics over HTTP and parses it with PyPI prometheus_client's own text parser (not the
bridge's code), then checks it.

  bridge_metrics_check.py during URL AXIS
      every family present with the axis label, histogram buckets cumulative, _count equal to
      the +Inf bucket, the daemon connected; scraped twice 1 s apart, the cycles advance
  bridge_metrics_check.py final URL AXIS STATS_JSON TIMING_JSON
      the same shape checks, and the counters equal the daemon's --stats-json at its exit
      (cycles, overruns, missed samples, E2E errors, latency samples and maximum, the final
      state, the faults, Q_hat), and the bridge saw every cycle from its attach on (received + missed)
"""
import json
import math
import sys
import time
import urllib.request

from prometheus_client.parser import text_string_to_metric_families

# family name as prometheus_client reports it (counters without _total) -> type
FAMILIES = {
    "pneuma_machine_state": "gauge",
    "pneuma_machine_state_code": "gauge",
    "pneuma_fault_latched": "gauge",
    "pneuma_tracking_error_meters": "gauge",
    "pneuma_q_hat_kilograms_per_second": "gauge",
    "pneuma_cycles": "counter",
    "pneuma_overruns": "counter",
    "pneuma_missed_samples": "counter",
    "pneuma_e2e_errors": "counter",
    "pneuma_can_frames": "counter",
    "pneuma_can_tx_errors": "counter",
    "pneuma_can_bus_off": "counter",
    "pneuma_state_samples_discarded": "counter",
    "pneuma_wake_latency_seconds": "histogram",
    "pneuma_exec_time_seconds": "histogram",
    "pneuma_wake_latency_min_seconds": "gauge",
    "pneuma_wake_latency_max_seconds": "gauge",
    "pneuma_exec_time_avg_seconds": "gauge",
    "pneuma_exec_time_max_seconds": "gauge",
    "pneuma_control_period_seconds": "gauge",
    "pneuma_realtime": "gauge",
    "pneuma_adaptation_on": "gauge",
    "pneuma_bridge_state_samples_received": "counter",
    "pneuma_bridge_state_samples_missed": "counter",
    "pneuma_bridge_daemon_connected": "gauge",
}
E2E_REASONS = {"crc", "counter", "length", "timeout"}


def scrape(url):
    with urllib.request.urlopen(url, timeout=5) as response:
        content_type = response.headers.get("Content-Type", "")
        assert response.status == 200, response.status
        assert content_type.startswith("text/plain; version=0.0.4"), content_type
        return response.read().decode("utf-8")


def parse(text, axis):
    """{family: (type, [(sample name, labels, value)])}, each sample's axis label checked."""
    families = {}
    for family in text_string_to_metric_families(text):
        name = family.name
        assert name not in families, f"family {name} twice"
        samples = []
        for s in family.samples:
            assert s.labels.get("axis") == axis, f"{s.name} {s.labels}: axis label is not {axis!r}"
            samples.append((s.name, s.labels, s.value))
        families[name] = (family.type, samples)
    return families


def value(families, family, sample=None, **labels):
    """The one sample of `family` (sample name `sample`, default the family's own or its
    _total) whose labels include `labels`."""
    names = {sample} if sample else {family, family + "_total"}
    found = [v for n, l, v in families[family][1] if n in names and all(l.get(k) == w for k, w in labels.items())]
    assert len(found) == 1, f"{family} {sample or ''} {labels}: {len(found)} samples"
    return found[0]


def check_shape(families):
    missing = [f for f in FAMILIES if f not in families]
    assert not missing, f"families missing: {missing}"
    for name, kind in FAMILIES.items():
        assert families[name][0] == kind, f"{name} is a {families[name][0]}, not a {kind}"
    reasons = {l["reason"] for _, l, _ in families["pneuma_e2e_errors"][1]}
    assert reasons == E2E_REASONS, reasons
    states = [l["state"] for _, l, v in families["pneuma_machine_state"][1] if v == 1]
    assert len(states) == 1, f"current states: {states}"
    assert len(families["pneuma_q_hat_kilograms_per_second"][1]) == 4
    buckets, count, total = histogram_shape(families, "pneuma_wake_latency_seconds")
    histogram_shape(families, "pneuma_exec_time_seconds")
    return states[0], buckets, count, total


def histogram_shape(families, name):
    """Checks one histogram family: buckets in le order up to +Inf, cumulative, _count equal to
    the +Inf bucket, a positive _sum with samples; returns (buckets, count, sum)."""
    samples = families[name][1]
    buckets = [(float(l["le"]), v) for n, l, v in samples if n.endswith("_bucket")]
    assert buckets == sorted(buckets), f"{name}: buckets not in le order: {buckets}"
    assert buckets[-1][0] == math.inf, f"{name}: no +Inf bucket"
    counts = [v for _, v in buckets]
    assert all(a <= b for a, b in zip(counts, counts[1:])), f"{name}: buckets not cumulative: {buckets}"
    count = value(families, name, f"{name}_count")
    assert count == counts[-1], f"{name}: _count {count} != +Inf bucket {counts[-1]}"
    total = value(families, name, f"{name}_sum")
    assert count == 0 or 0 < total, f"{name}: _sum {total} with {count} samples"
    return buckets, count, total


def during(url, axis):
    first = parse(scrape(url), axis)
    state, buckets, count, _ = check_shape(first)
    assert value(first, "pneuma_bridge_daemon_connected") == 1, "daemon not connected"
    time.sleep(1.5)
    second = parse(scrape(url), axis)
    check_shape(second)
    c1, c2 = value(first, "pneuma_cycles"), value(second, "pneuma_cycles")
    assert c2 > c1, f"cycles did not advance: {c1} -> {c2}"
    print(f"bridge metrics during the run: {len(first)} families, state {state}, cycles {c1:.0f} -> {c2:.0f}, "
          f"latency buckets {[(le * 1e6, int(v)) for le, v in buckets]} of {count:.0f}")


def final(url, axis, stats_path, timing_path):
    stats, timing = json.load(open(stats_path)), json.load(open(timing_path))
    families = parse(scrape(url), axis)
    state, buckets, count, total = check_shape(families)
    cycles = stats["cycles"]
    figures = {
        "cycles": (value(families, "pneuma_cycles"), cycles),
        "overruns": (value(families, "pneuma_overruns"), stats["overruns"]),
        "missed samples": (value(families, "pneuma_missed_samples"), stats["missed_samples"]),
        "E2E errors (crc+counter+length)": (
            sum(value(families, "pneuma_e2e_errors", reason=r) for r in ("crc", "counter", "length")),
            stats["e2e_errors"],
        ),
        "latency samples (_count)": (count, cycles),
        "execution-time samples (_count)": (
            value(families, "pneuma_exec_time_seconds", "pneuma_exec_time_seconds_count"), cycles),
        "machine state": (state, timing["final_state"]),
    }
    for name, (got, expected) in figures.items():
        assert got == expected, f"{name}: /metrics {got} != daemon {expected}"
    max_us = value(families, "pneuma_wake_latency_max_seconds") * 1e6
    assert abs(max_us - stats["wake_latency_us"]["max"]) < 1.0, f"latency max {max_us} us != {stats['wake_latency_us']['max']}"
    assert abs(total / count * 1e6 - stats["wake_latency_us"]["avg"]) < 1.0, "latency mean disagrees"
    exec_max_us = value(families, "pneuma_exec_time_max_seconds") * 1e6
    assert abs(exec_max_us - stats["exec_time_us"]["max"]) < 1.0, f"execution max {exec_max_us} us != {stats['exec_time_us']['max']}"
    latched = {l["fault"] for _, l, v in families["pneuma_fault_latched"][1] if v == 1}
    assert latched <= {f["fault"] for f in stats["faults"]}, f"latched {latched}, daemon {stats['faults']}"
    if state == "Running":
        q_hat = [value(families, "pneuma_q_hat_kilograms_per_second", index=str(i)) for i in range(4)]
        assert q_hat == stats["q_hat_kgps"]["last"], f"Q_hat {q_hat} != {stats['q_hat_kgps']['last']}"
    received = value(families, "pneuma_bridge_state_samples_received")
    missed = value(families, "pneuma_bridge_state_samples_missed")
    # the bridge subscribes once the daemon's services exist (polling every 50 ms): it may
    # attach a few cycles into the run, and sees every cycle after that
    late = cycles - (received + missed)
    assert 0 <= late < 2000, f"bridge received {received} + missed {missed} of {cycles} cycles"
    assert value(families, "pneuma_bridge_daemon_connected") == 0, "daemon still shown connected"
    print("bridge metrics at the end equal the daemon's stats: "
          + ", ".join(f"{name} {got}" for name, (got, _) in figures.items())
          + f"; latency max {max_us:.1f} us; bridge received {received:.0f}, missed {missed:.0f}, attached after {late:.0f} cycles; faults {sorted(latched) or 'none'}")


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "during":
        during(sys.argv[2], sys.argv[3])
    elif len(sys.argv) == 6 and sys.argv[1] == "final":
        final(*sys.argv[2:])
    else:
        sys.exit(__doc__)
