#!/usr/bin/env python3
"""`pneuma-plant serve --profile cia401` against an independent CANopen master: the PyPI
`canopen` package over python-can's cannelloni backend (PyPI can-cannelloni, a TCP client
of the node's cannelloni TCP server). canopen reads the node's EDS
(plant-emulator/pneuma-plant-cia401.eds) and then, step by step:

1. reset communication, boot-up; SDO reads of 0x1000 (CiA 401) and 0x1008;
2. remaps TPDO1 to 0x6401:1..4 with transmission type 1 and disables TPDO2 (node.tpdo,
   save()), maps RPDO1 to 0x6411:1 (node.rpdo, save());
3. NMT start, SYNC every 10 ms: TPDO1 answers each SYNC with a plant at rest (position
   near its initial 0.5 m, p1 and p2 near (p_s + p_atm) / 2, supply near 7e5 Pa);
4. RPDO1 = 24000 (u > 0): the position rises;
5. consumer heartbeat 0x1016:1 = master << 16 | 200 ms, the master's heartbeat every 50 ms,
   RPDO1 = 15000 (u < 0, the piston moves in); the master then stops its heartbeat: EMCY
   0x8130, 0x6411:1 reads the error value 16384 (closed centre), the node is
   pre-operational, the piston stops;
6. every EDS object with a default equals the node's SDO answer (objects the master changed
   and the analog inputs skipped).

Usage: cia401_canopen.py PORT EDS_FILE, with `pneuma-plant serve --profile cia401 --clock
realtime --bus cannelloni-tcp-server:127.0.0.1:PORT` running (scripts/checks/45-cia401-python.sh
starts and stops it). Prints PASS/FAIL per step; exits non-zero on any failure.
"""
import sys
import threading
import time

import can
import canopen

NODE = 0x10
MASTER = 0x01
STROKE_M = 1.0
SUPPLY_PA = 7.0e5
P_MID_PA = 0.5 * (7.0e5 + 1.013e5)
INITIAL_POSITION_M = 0.5
RAW_FULL = 32767
PRESSURE_FULL_PA = 1.0e6


def position_m(raw):
    return raw / RAW_FULL * STROKE_M


def pressure_pa(raw):
    return raw / RAW_FULL * PRESSURE_FULL_PA


class Steps:
    def __init__(self):
        self.failures = 0

    def check(self, name, ok, detail=""):
        print(f"{'PASS' if ok else 'FAIL'} {name}{': ' + detail if detail else ''}", flush=True)
        if not ok:
            self.failures += 1
        return ok


def connect(network, port, timeout=15.0):
    end = time.monotonic() + timeout
    while True:
        try:
            network.connect(interface="cannelloni", channel=f"127.0.0.1:{port}", reconnect=False)
            return
        except Exception:  # server not listening yet
            if time.monotonic() > end:
                raise
            time.sleep(0.1)


def inputs(node, timeout=1.0):
    """The next TPDO1 (position, p1, p2, supply raw)."""
    tpdo = node.tpdo[1]
    if tpdo.wait_for_reception(timeout=timeout) is None:
        return None
    return [tpdo[i].raw for i in range(4)]


class Heartbeat(threading.Thread):
    """The master's own heartbeat producer (0x700 + MASTER, operational)."""

    def __init__(self, network, period_s):
        super().__init__(daemon=True)
        self.network = network
        self.period_s = period_s
        self.running = threading.Event()
        self.running.set()

    def run(self):
        while self.running.is_set():
            self.network.send_message(0x700 + MASTER, [0x05])
            time.sleep(self.period_s)


def main():
    port, eds = int(sys.argv[1]), sys.argv[2]
    network = canopen.Network()
    steps = Steps()
    try:
        connect(network, port)
        node = network.add_node(NODE, eds)
        node.sdo.RESPONSE_TIMEOUT = 1.0

        # 1. boot-up and identity
        # the boot-up may come before a wait_for_bootup() would start listening: collect
        # the heartbeat states from before the reset on
        states = []
        node.nmt.add_heartbeat_callback(states.append)
        node.nmt.state = "RESET COMMUNICATION"
        end = time.monotonic() + 5.0
        while 0 not in states and time.monotonic() < end:
            time.sleep(0.01)
        steps.check("boot-up after reset communication", 0 in states, f"states {states[:5]}")
        device_type = node.sdo[0x1000].raw
        steps.check("0x1000 device type is CiA 401", device_type & 0xFFFF == 0x0191,
                    f"0x{device_type:08X}")
        steps.check("0x1000 analog in + analog out", device_type == 0x000C0191, f"0x{device_type:08X}")
        name = node.sdo[0x1008].raw
        steps.check("0x1008 device name", name == "pneuma-plant CiA 401 emulator", repr(name))

        # 2. PDO configuration (pre-operational)
        node.tpdo.read()
        node.rpdo.read()
        tpdo1 = node.tpdo[1]
        tpdo1.clear()
        for sub in range(1, 5):
            tpdo1.add_variable(0x6401, sub)
        tpdo1.trans_type = 1
        tpdo1.event_timer = 0
        tpdo1.enabled = True
        tpdo1.save()
        node.tpdo[2].enabled = False
        node.tpdo[2].save()
        rpdo1 = node.rpdo[1]
        rpdo1.clear()
        rpdo1.add_variable(0x6411, 1)
        rpdo1.trans_type = 255
        rpdo1.enabled = True
        rpdo1.save()
        mapped = [node.sdo[0x1A00][s].raw for s in range(0, 5)]
        steps.check("TPDO1 remapped to 0x6401:1..4 by SDO",
                    mapped == [4, 0x64010110, 0x64010210, 0x64010310, 0x64010410], str(mapped))
        steps.check("TPDO1 type 1, TPDO2 disabled",
                    node.sdo[0x1800][2].raw == 1 and node.sdo[0x1801][1].raw & 0x80000000 != 0)
        steps.check("RPDO1 mapped to 0x6411:1",
                    node.sdo[0x1600][1].raw == 0x64110110 and node.sdo[0x1400][1].raw == 0x210)

        # 3. operational, SYNC every 10 ms: a plant at rest
        node.nmt.state = "OPERATIONAL"
        network.sync.start(0.01)
        time.sleep(0.1)
        rest = inputs(node)
        if steps.check("TPDO1 answers the SYNCs", rest is not None):
            y, p1, p2, ps = position_m(rest[0]), pressure_pa(rest[1]), pressure_pa(rest[2]), pressure_pa(rest[3])
            steps.check("at rest: position near its initial value", abs(y - INITIAL_POSITION_M) < 0.01, f"{y:.4f} m")
            steps.check("at rest: p1, p2 near (p_s + p_atm)/2",
                        abs(p1 - P_MID_PA) < 2e4 and abs(p2 - P_MID_PA) < 2e4, f"{p1:.0f} Pa, {p2:.0f} Pa")
            steps.check("at rest: supply near p_s", abs(ps - SUPPLY_PA) < 1e3, f"{ps:.0f} Pa")
            # one TPDO per SYNC (cannelloni frames carry no timestamps: count them)
            received = []
            tpdo1.add_callback(lambda _map: received.append(time.monotonic()))
            time.sleep(0.5)
            tpdo1.callbacks.clear()
            steps.check("one TPDO1 per SYNC (10 ms)", 25 <= len(received) <= 75,
                        f"{len(received)} in 0.5 s")

        # 4. the valve through the RPDO
        rpdo1[0].raw = 24000
        rpdo1.transmit()
        time.sleep(0.1)
        moved = inputs(node)
        output = node.sdo[0x6411][1].raw
        steps.check("0x6411:1 = the RPDO's value", output == 24000, str(output))
        if rest is not None and moved is not None:
            steps.check("raw 24000 (u > 0) moves the piston out", moved[0] > rest[0] + 30,
                        f"{position_m(rest[0]):.4f} -> {position_m(moved[0]):.4f} m")

        # 5. heartbeat consumer: the master goes quiet while the piston moves (slowly in)
        heartbeat = Heartbeat(network, 0.05)
        heartbeat.start()
        node.nmt.state = "PRE-OPERATIONAL"
        node.sdo[0x1016][1].raw = (MASTER << 16) | 200
        rpdo1[0].raw = 15000
        node.nmt.state = "OPERATIONAL"
        time.sleep(0.05)
        rpdo1.transmit()
        time.sleep(0.4)
        steps.check("with the master's heartbeat: still operational",
                    node.nmt.state == "OPERATIONAL" and node.sdo[0x6411][1].raw == 15000,
                    f"{node.nmt.state}")
        a = inputs(node)[0]
        time.sleep(0.1)
        b = inputs(node)[0]
        steps.check("before the timeout the piston moves in", b < a - 30, f"{a} -> {b}")
        node.emcy.reset()
        heartbeat.running.clear()
        heartbeat.join()
        try:
            emcy = node.emcy.wait(0x8130, timeout=2.0)
        except Exception:
            emcy = None
        steps.check("EMCY 0x8130 after the consumer time", emcy is not None and emcy.code == 0x8130,
                    f"{emcy}")
        time.sleep(0.2)
        error_output = node.sdo[0x6411][1].raw
        steps.check("0x6411:1 went to the error value 16384", error_output == 16384, str(error_output))
        steps.check("error register 0x1001 set", node.sdo[0x1001].raw & 0x11 == 0x11)
        try:
            node.nmt.wait_for_heartbeat(1.0)
        except Exception:
            pass
        steps.check("error behaviour: pre-operational", node.nmt.state == "PRE-OPERATIONAL", node.nmt.state)
        # the piston stops (no TPDOs in pre-operational: read 0x6401:1 by SDO)
        time.sleep(0.3)
        a = node.sdo[0x6401][1].raw
        time.sleep(0.3)
        b = node.sdo[0x6401][1].raw
        steps.check("the piston stops at the error value", abs(b - a) <= 30 and 0 < b < RAW_FULL,
                    f"{position_m(a):.4f} -> {position_m(b):.4f} m")
        network.sync.stop()

        # 6. the EDS against the node
        od = canopen.import_od(eds, NODE)
        changed = {(0x1016, 1), (0x1800, 1), (0x1800, 2), (0x1801, 1), (0x1A00, 0), (0x1400, 1),
                   (0x1600, 0), (0x6411, 1), (0x1001, 0), (0x1801, 5)}
        changed |= {(0x1A00, s) for s in range(1, 9)} | {(0x1600, s) for s in range(1, 9)}
        compared = mismatches = 0
        for obj in od.values():
            variables = [obj] if isinstance(obj, canopen.objectdictionary.ODVariable) else list(obj.values())
            for var in variables:
                key = (var.index, var.subindex)
                if var.default is None or key in changed:
                    continue
                value = node.sdo.upload(var.index, var.subindex)
                expected = var.encode_raw(var.default)
                compared += 1
                if value != expected:
                    mismatches += 1
                    print(f"  0x{var.index:04X}:{var.subindex}: node {value.hex()} EDS {expected.hex()}")
        steps.check("EDS defaults = the node's SDO answers", mismatches == 0 and compared > 50,
                    f"{compared} objects compared, {mismatches} differ")
    except Exception as error:  # any exception is a failed run
        steps.check("run without exceptions", False, repr(error))
    finally:
        try:
            network.sync.stop()
        except Exception:
            pass
        try:
            network.disconnect()
        except Exception:
            pass
    print(f"cia401 canopen master: {'PASS' if steps.failures == 0 else 'FAIL'} "
          f"({steps.failures} failed)")
    return 1 if steps.failures else 0


if __name__ == "__main__":
    sys.exit(main())
