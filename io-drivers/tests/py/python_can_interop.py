#!/usr/bin/env python3
"""python-can's cannelloni backend (PyPI can-cannelloni, a TCP client) against io-drivers'
cannelloni TCP server, in both directions:

1. python-can sends frames -> `pneuma-can dump --bus cannelloni-tcp-server:...` prints them.
2. `pneuma-can send --bus cannelloni-tcp-server:...` sends frames -> python-can receives them.

Usage: python_can_interop.py PNEUMA_CAN_BINARY. Exits non-zero on any mismatch.
"""
import socket
import subprocess
import sys
import time

import can


def free_port():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


def connect(port, timeout=10.0):
    """Connects python-can to the server once it listens."""
    end = time.monotonic() + timeout
    while True:
        try:
            return can.Bus(interface="cannelloni", channel=f"127.0.0.1:{port}", reconnect=False)
        except Exception:  # server not listening yet
            if time.monotonic() > end:
                raise
            time.sleep(0.1)


def candump_text(msg):
    """The frame as pneuma-can (and cansend) write it."""
    ident = f"{msg.arbitration_id:08X}" if msg.is_extended_id else f"{msg.arbitration_id:03X}"
    if msg.is_remote_frame:
        return f"{ident}#R"
    return f"{ident}#{bytes(msg.data).hex().upper()}"


def python_to_pneuma(binary):
    port = free_port()
    messages = [
        can.Message(arbitration_id=0x080, data=[7], is_extended_id=False),
        can.Message(arbitration_id=0x190, data=bytes.fromhex("00806666CD4C070E"), is_extended_id=False),
        can.Message(arbitration_id=0x1ABCDEF0, data=[1, 2, 3], is_extended_id=True),
        can.Message(arbitration_id=0x7FF, is_remote_frame=True, is_extended_id=False),
        can.Message(arbitration_id=0x123, data=b"", is_extended_id=False),
    ]
    dump = subprocess.Popen(
        [binary, "dump", "--bus", f"cannelloni-tcp-server:127.0.0.1:{port}", "--count", str(len(messages)), "--duration", "20"],
        stdout=subprocess.PIPE, text=True)
    bus = connect(port)
    try:
        for msg in messages:
            bus.send(msg)
        out, _ = dump.communicate(timeout=30)
    finally:
        bus.shutdown()
    lines = out.splitlines()
    failures = 0
    if len(lines) != len(messages):
        print(f"FAIL python-can -> pneuma-can: {len(lines)} lines for {len(messages)} frames:\n{out}")
        return 1
    for msg, text_line in zip(messages, lines):
        expected = candump_text(msg)
        if f" {expected}" not in text_line:
            print(f"FAIL python-can -> pneuma-can: expected {expected} in {text_line!r}")
            failures += 1
    if "TPDO1 position=0.500008 m p1=400000 Pa" not in lines[1] or "e2e=ok" not in lines[1]:
        print(f"FAIL: TPDO1 not decoded: {lines[1]!r}")
        failures += 1
    print(f"python-can -> pneuma-can: {len(messages)} frames, {failures} mismatches")
    return failures


def pneuma_to_python(binary):
    port = free_port()
    frames = ["080#09", "190#00806666CD4C070E", "1ABCDEF0#010203", "7FF#R", "123#"]
    sender = subprocess.Popen(
        [binary, "send", "--bus", f"cannelloni-tcp-server:127.0.0.1:{port}", "--connect-timeout", "15", "--linger-ms", "500", *frames])
    bus = connect(port)
    received = []
    try:
        end = time.monotonic() + 10
        while len(received) < len(frames) and time.monotonic() < end:
            msg = bus.recv(0.5)
            if msg is not None:
                received.append(msg)
    finally:
        bus.shutdown()
    sender.wait(timeout=30)
    failures = 0
    if sender.returncode != 0:
        print(f"FAIL pneuma-can send exited {sender.returncode}")
        failures += 1
    got = [candump_text(m) for m in received]
    if got != frames:
        print(f"FAIL pneuma-can -> python-can: sent {frames}, python-can received {got}")
        failures += 1
    print(f"pneuma-can -> python-can: {len(received)} of {len(frames)} frames, {failures} mismatches")
    return failures


def main():
    binary = sys.argv[1]
    failures = python_to_pneuma(binary) + pneuma_to_python(binary)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
