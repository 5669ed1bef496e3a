#!/usr/bin/env python3
"""An independent master for `pneuma-plant serve`, in Python: python-can (its cannelloni
backend, a TCP client) for the bus and cantools with io-drivers/pneuma-daq.dbc for every frame,
with its own CRC-8. Nothing here uses the Rust codec.

It starts the node as a cannelloni TCP server, waits for the heartbeat, sends NMT start, then
runs SYNC cycles: decodes TPDO1/TPDO2 with the DBC, checks counter and CRC, sends RPDO1 (valve
0.4 with enable from cycle 20), stops sending RPDOs and expects the DAQ's EMCY rpdo_timeout.
At the end it compares the decoded values with the node's trace (the true plant state, within
one count) and its JSON summary.

Usage: plant_master.py PNEUMA_PLANT_BINARY PNEUMA_DAQ_DBC. Exits non-zero on any failure.
"""
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time

import can
import cantools

NODE_ID = 0x10
CYCLES = 200
ENABLE_FROM = 20


def crc8_sae_j1850(data: bytes) -> int:
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def e2e_crc(cob_id: int, body: bytes) -> int:
    return crc8_sae_j1850(cob_id.to_bytes(2, "little") + body)


def free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def connect(port, timeout=15.0):
    end = time.monotonic() + timeout
    while True:
        try:
            return can.Bus(interface="cannelloni", channel=f"127.0.0.1:{port}", reconnect=False)
        except Exception:  # the node is not listening yet
            if time.monotonic() > end:
                raise
            time.sleep(0.1)


class Master:
    def __init__(self, bus, db):
        self.bus = bus
        self.db = db
        self.counter = 0
        self.failures = []

    def send(self, name, **signals):
        message = self.db.get_message_by_name(name)
        data = bytearray(message.encode(signals, strict=True))
        if "crc" in signals:
            data[-1] = e2e_crc(message.frame_id, bytes(data[:-1]))
        self.bus.send(can.Message(arbitration_id=message.frame_id, data=data, is_extended_id=False))

    def fail(self, text):
        print(f"FAIL {text}")
        self.failures.append(text)

    def recv_until(self, predicate, timeout):
        """Frames until predicate(message, decoded) holds; returns (message, decoded) or None."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.bus.recv(max(0.0, end - time.monotonic()))
            if msg is None:
                continue
            try:
                decoded = self.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
            except Exception:
                continue  # not a message of the DBC
            if predicate(msg, decoded):
                return msg, decoded
        return None

    def heartbeat(self, state, timeout=10.0):
        hb = self.db.get_message_by_name("HEARTBEAT").frame_id
        return self.recv_until(lambda m, d: m.arbitration_id == hb and d["state"] == state, timeout)

    def cycle(self, rpdo):
        """SYNC, TPDO1 + TPDO2 checked; then RPDO1 if rpdo = (valve, enable). Returns
        (tpdo1, tpdo2, emcy codes, round trip s)."""
        self.counter = self.counter % 240 + 1
        sent = time.monotonic()
        self.send("SYNC", counter=self.counter)
        ids = {self.db.get_message_by_name(n).frame_id: n for n in ("TPDO1", "TPDO2", "EMCY")}
        got = {}
        emcy = []
        end = sent + 2.0
        while ("TPDO1" not in got or "TPDO2" not in got) and time.monotonic() < end:
            msg = self.bus.recv(max(0.0, end - time.monotonic()))
            if msg is None or msg.arbitration_id not in ids:
                continue
            name = ids[msg.arbitration_id]
            decoded = self.db.decode_message(msg.arbitration_id, msg.data, decode_choices=False)
            if name == "EMCY":
                emcy.append(decoded["error_code"])
                continue
            expected_crc = e2e_crc(msg.arbitration_id, bytes(msg.data[:-1]))
            if decoded["crc"] != expected_crc:
                self.fail(f"cycle {self.counter}: {name} CRC {decoded['crc']:#04x}, expected {expected_crc:#04x}")
            if decoded["counter"] != self.counter:
                self.fail(f"{name} counter {decoded['counter']}, SYNC was {self.counter}")
            got[name] = decoded
        round_trip = time.monotonic() - sent
        if "TPDO1" not in got or "TPDO2" not in got:
            self.fail(f"SYNC {self.counter}: no answer ({sorted(got)})")
        if rpdo is not None:
            valve, enable = rpdo
            self.send("RPDO1", valve=valve, enable=int(enable), counter=self.counter, crc=0)
        return got.get("TPDO1"), got.get("TPDO2"), emcy, round_trip


def main():
    binary, dbc = sys.argv[1], sys.argv[2]
    db = cantools.database.load_file(dbc)
    port = free_port()
    workdir = tempfile.mkdtemp(prefix="plant-master-")
    summary_path = os.path.join(workdir, "summary.json")
    trace_path = os.path.join(workdir, "trace.csv")
    node = subprocess.Popen(
        [binary, "serve", "--bus", f"cannelloni-tcp-server:127.0.0.1:{port}",
         "--summary-json", summary_path, "--trace-csv", trace_path],
        stdout=subprocess.DEVNULL, env={**os.environ, "RUST_LOG": "warn"})
    bus = connect(port)
    master = Master(bus, db)
    answers = []
    emcy_after_stop = []
    try:
        if master.heartbeat(0x7F) is None:
            master.fail("no pre-operational heartbeat")
        master.send("NMT", command=1, node=NODE_ID)
        if master.heartbeat(0x05, timeout=5.0) is None:
            master.fail("no operational heartbeat after NMT start")
        for k in range(CYCLES):
            enable = k >= ENABLE_FROM
            answers.append(master.cycle((0.4 if enable else 0.0, enable)))
        # RPDOs stop: the DAQ must go to the safe state and say so
        for _ in range(6):
            _, tpdo2, emcy, _ = master.cycle(None)
            emcy_after_stop.extend(emcy)
        last_status = tpdo2
    finally:
        bus.shutdown()
        node.send_signal(signal.SIGTERM)
        node.wait(timeout=20)
    if node.returncode != 0:
        master.fail(f"pneuma-plant serve exited {node.returncode}")
    rpdo_timeout = 0x8250
    if rpdo_timeout not in emcy_after_stop:
        master.fail(f"no EMCY rpdo_timeout after the RPDOs stopped (got {emcy_after_stop})")
    if not last_status or last_status["status_safe_state"] != 1:
        master.fail(f"TPDO2 does not report the safe state: {last_status}")

    # decoded values against the node's own trace (true states), within one count
    with open(trace_path) as f:
        rows = [list(map(float, line.split(","))) for line in f.read().splitlines()[1:] if line]
    with open(summary_path) as f:
        summary = json.load(f)
    position_count = 1.0 / 65535
    pressure_count = 1.0e6 / 65535
    worst = [0.0, 0.0, 0.0]
    for k, (tpdo1, tpdo2, _, _) in enumerate(answers):
        if tpdo1 is None or k >= len(rows):
            continue
        _, u, y, _, p1, p2 = rows[k][:6]
        errors = [abs(tpdo1["position"] - y) / position_count,
                  abs(tpdo1["p1"] - p1) / pressure_count, abs(tpdo1["p2"] - p2) / pressure_count]
        worst = [max(a, b) for a, b in zip(worst, errors)]
        if any(e > 1.0 + 1e-6 for e in errors):
            master.fail(f"cycle {k}: TPDO1 {tpdo1} vs plant y={y} p1={p1} p2={p2}")
        if abs(tpdo2["supply"] - 7.0e5) > pressure_count or abs(tpdo2["temperature"] - 293.15) > 0.006:
            master.fail(f"cycle {k}: TPDO2 {tpdo2}")
        if tpdo2["status_enabled"] != (1 if k > ENABLE_FROM else 0):
            master.fail(f"cycle {k}: status_enabled {tpdo2['status_enabled']}")
        expected_u = round(0.4 * 32767) / 32767 if k >= ENABLE_FROM else 0.0
        if abs(u - expected_u) > 1e-12:
            master.fail(f"cycle {k}: applied command {u}, sent {expected_u}")
    moved = answers[-1][0]["position"] - answers[ENABLE_FROM][0]["position"]
    if moved < 0.005:
        master.fail(f"the piston moved only {moved} m under valve 0.4")
    if summary.get("syncs") != CYCLES + 6 or summary.get("safe_state_events") != 1:
        master.fail(f"summary: syncs {summary.get('syncs')}, safe_state_events {summary.get('safe_state_events')}")
    trips = sorted(a[3] for a in answers)
    print(f"python-can + cantools master: {len(answers) + 6} SYNC cycles over cannelloni TCP, "
          f"round trip median {trips[len(trips) // 2] * 1e3:.2f} ms, max {trips[-1] * 1e3:.2f} ms; "
          f"worst |TPDO - plant| in counts: position {worst[0]:.2f}, p1 {worst[1]:.2f}, p2 {worst[2]:.2f}; "
          f"piston moved {moved * 1e3:.1f} mm; EMCYs after the RPDOs stopped: {[hex(c) for c in emcy_after_stop]}; "
          f"{len(master.failures)} failures")
    return 1 if master.failures else 0


if __name__ == "__main__":
    sys.exit(main())
