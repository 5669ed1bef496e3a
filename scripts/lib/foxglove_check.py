#!/usr/bin/env python3
"""An independent Foxglove WebSocket client of pneuma-bridge (scripts/checks/48-bridge-foxglove.sh),
written from the protocol (ws-protocol v1 messages; PyPI `websockets`), not from the bridge's code:

  foxglove_check.py --url ws://127.0.0.1:PORT --axis AXIS [--json OUT]

1. connects offering the SDK's subprotocol, reads `serverInfo` and `advertise`: the state,
   diagnostics and events channels on the MCAP log's topics, JSON with the log's JSON schemas;
2. opens a second client that subscribes to state and then stops reading (a stalled viewer, kept
   connected to the end), subscribes to state (and diagnostics), waits for the axis to run, then counts the state
   messages that arrive within one second (binary opcode 1: u8 opcode, u32 subscription id,
   u64 timestamp, JSON payload), each decoded with finite y, y_d, u: at least --min-rate;
3. sets the kp gain parameter in range: answered with the value set, an info status, and the
   next diagnostics the daemon publishes carry it; then out of range: answered with the value
   before, a warning status naming the reason, and the daemon's gains unchanged.
Exits 1 with the reason on the first failed expectation; prints the figures as JSON.
"""

import argparse
import asyncio
import json
import math
import struct
import sys
import time

from websockets.asyncio.client import connect

# foxglove.sdk.v1 is what the Foxglove SDK's server negotiates (ws-protocol's messages under the
# SDK's name); foxglove.websocket.v1 is the older ws-protocol name, offered second.
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
OP_MESSAGE_DATA = 1
KP_RANGE = (4.0, 400.0)  # the daemon's default limits.gains for kp (shm-schema GainRanges)


class CheckFailed(Exception):
    pass


def expect(condition, message):
    if not condition:
        raise CheckFailed(message)


class Client:
    def __init__(self, ws):
        self.ws = ws
        self.channels = {}
        self.subscriptions = {}
        self.statuses = []
        self.answers = {}
        self.diagnostics = []
        self.state = []

    async def next_frame(self, timeout):
        frame = await asyncio.wait_for(self.ws.recv(), timeout)
        now = time.monotonic_ns()
        if isinstance(frame, bytes):
            expect(len(frame) >= 13, f"binary frame of {len(frame)} bytes")
            opcode, sub_id, stamp = struct.unpack_from("<BIQ", frame, 0)
            if opcode != OP_MESSAGE_DATA:
                return None
            topic = self.subscriptions.get(sub_id)
            expect(topic is not None, f"message for unknown subscription {sub_id}")
            message = json.loads(frame[13:])
            entry = (now, stamp, message)
            if topic.endswith("/state"):
                self.state.append(entry)
            elif topic.endswith("/diagnostics"):
                self.diagnostics.append(entry)
            return ("data", topic)
        message = json.loads(frame)
        op = message.get("op")
        if op == "advertise":
            for channel in message["channels"]:
                self.channels[channel["topic"]] = channel
        elif op == "status":
            self.statuses.append((now, message))
        elif op == "parameterValues":
            self.answers[message.get("id")] = (now, message["parameters"])
        return (op, message)

    async def until(self, predicate, timeout, what):
        deadline = time.monotonic() + timeout
        while not predicate():
            left = deadline - time.monotonic()
            expect(left > 0, f"timed out after {timeout} s waiting for {what}")
            try:
                await self.next_frame(left)
            except asyncio.TimeoutError:
                pass

    async def send(self, message):
        await self.ws.send(json.dumps(message))


def check_channel(channel, topic, schema_name, fields):
    expect(channel["encoding"] == "json", f"{topic}: encoding {channel['encoding']}")
    expect(channel.get("schemaName") == schema_name, f"{topic}: schema {channel.get('schemaName')}")
    expect(channel.get("schemaEncoding") == "jsonschema", f"{topic}: schema encoding {channel.get('schemaEncoding')}")
    schema = json.loads(channel["schema"])
    missing = [f for f in fields if f not in schema["properties"]]
    expect(not missing, f"{topic}: schema lacks {missing}")


async def set_kp(client, name, value, request_id):
    seen = len(client.statuses)
    await client.send({"op": "setParameters", "id": request_id, "parameters": [{"name": name, "value": float(value)}]})
    await client.until(lambda: request_id in client.answers, 5, f"the answer to {request_id}")
    answered_ns, parameters = client.answers[request_id]
    values = {p["name"]: p.get("value") for p in parameters}
    expect(name in values, f"{request_id}: answer lacks {name}: {parameters}")
    def about():
        return [m for _, m in client.statuses[seen:] if name in m["message"]]
    await client.until(about, 5, f"a status about {name}")
    status = about()[0]
    return answered_ns, values[name], status


async def next_diagnostics_after(client, t_ns):
    """The first diagnostics record the daemon took more than 10 ms (ten cycles) after t_ns: one
    taken in the same millisecond as the answer may still carry the cycle before the command."""
    def found():
        return next((m for _, _, m in client.diagnostics if m["monotonic_ns"] > t_ns + 10_000_000), None)
    await client.until(lambda: found() is not None, 5, "the next diagnostics record")
    return found()


async def run(args):
    figures = {}
    async with connect(args.url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=10) as ws:
        client = Client(ws)
        figures["subprotocol"] = ws.subprotocol
        op, info = await client.next_frame(5)
        expect(op == "serverInfo", f"first message is {op}, not serverInfo")
        expect("parameters" in info.get("capabilities", []), f"capabilities {info.get('capabilities')}")
        figures["server_name"] = info.get("name")
        prefix = f"/pneuma/{args.axis}"
        topics = {f"{prefix}/state": ("pneuma.StateSample.v1", ["y", "y_d", "u", "p1", "p2", "q_hat"]),
                  f"{prefix}/diagnostics": ("pneuma.Diagnostics.v1", ["gains", "latency_histogram", "q_hat"]),
                  f"{prefix}/events": ("pneuma.EventRecord.v1", ["kind", "text"])}
        await client.until(lambda: all(t in client.channels for t in topics), 5, f"advertise of {list(topics)}")
        for topic, (schema_name, fields) in topics.items():
            check_channel(client.channels[topic], topic, schema_name, fields)
        figures["advertised"] = sorted(client.channels)
        # a viewer that stops reading: subscribed to state, never read again (websockets stops
        # reading its socket after one queued frame); the bridge's per-client backlog drops its
        # messages, and the rate below is measured with it connected
        stalled = await connect(args.url, subprotocols=SUBPROTOCOLS, max_size=None, max_queue=1, open_timeout=10)
        slow = Client(stalled)
        await slow.until(lambda: f"{prefix}/state" in slow.channels, 5, "advertise (stalled client)")
        await slow.send({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": slow.channels[f"{prefix}/state"]["id"]}]})
        figures["stalled_client_connected_during_the_test"] = True
        for sub_id, topic in ((1, f"{prefix}/state"), (2, f"{prefix}/diagnostics")):
            client.subscriptions[sub_id] = topic
        await client.send({"op": "subscribe", "subscriptions": [
            {"id": sub_id, "channelId": client.channels[topic]["id"]} for sub_id, topic in client.subscriptions.items()]})

        # --- the rate: one second of state while Running
        await client.until(lambda: client.state and client.state[-1][2]["machine_state"] == 3, 20, "the axis Running")
        start = len(client.state)
        t0 = time.monotonic_ns()
        while time.monotonic_ns() - t0 < 1_000_000_000:
            try:
                await client.next_frame(max(0.001, (t0 + 1_000_000_000 - time.monotonic_ns()) / 1e9))
            except asyncio.TimeoutError:
                pass
        second = [m for t, _, m in client.state[start:] if t - t0 < 1_000_000_000]
        for m in second:
            for field in ("y", "y_d", "u"):
                expect(isinstance(m.get(field), (int, float)) and math.isfinite(m[field]), f"state {field} = {m.get(field)}")
        cycles = [m["cycle"] for m in second]
        figures["state_messages_in_1s"] = len(second)
        figures["state_daemon_span_s"] = (second[-1]["monotonic_ns"] - second[0]["monotonic_ns"]) / 1e9 if second else 0
        figures["state_cycle_step"] = (cycles[-1] - cycles[0]) / max(1, len(cycles) - 1) if cycles else 0
        expect(len(second) >= args.min_rate, f"{len(second)} state messages in one second, want >= {args.min_rate}")

        # --- parameters
        name = f"{prefix}/gains/kp"
        await client.send({"op": "getParameters", "id": "get0", "parameterNames": []})
        await client.until(lambda: "get0" in client.answers, 5, "getParameters")
        _, parameters = client.answers["get0"]
        figures["parameters"] = sorted(p["name"] for p in parameters)
        expect(not any(p["name"].endswith("/machine") for p in parameters), "arm/disarm/reset offered by default")
        deadline = time.monotonic() + 5
        before = {p["name"]: p.get("value") for p in parameters}.get(name)
        while before is None:
            # the gains come with the daemon's diagnostics (about once a second)
            expect(time.monotonic() < deadline, f"{name} has no value: {parameters}")
            await asyncio.sleep(0.3)
            rid = f"get{time.monotonic_ns()}"
            await client.send({"op": "getParameters", "id": rid, "parameterNames": [name]})
            await client.until(lambda: rid in client.answers, 5, "getParameters")
            before = {p["name"]: p.get("value") for p in client.answers[rid][1]}.get(name)
        diag0 = await next_diagnostics_after(client, 0)
        gains0 = diag0["gains"]
        expect(math.isclose(gains0[0], before), f"parameter kp {before} != daemon's kp {gains0[0]}")
        new = min(KP_RANGE[1], before * 1.25) if before * 1.25 <= KP_RANGE[1] else before * 0.8
        answered_ns, value, status = await set_kp(client, name, new, "set-in-range")
        expect(math.isclose(value, new), f"in range: answered kp {value}, set {new}")
        expect(status["level"] == 0 and "accepted" in status["message"], f"in range: status {status}")
        diag1 = await next_diagnostics_after(client, answered_ns)
        expect(math.isclose(diag1["gains"][0], new), f"in range: the daemon's next kp is {diag1['gains'][0]}, set {new}")
        expect(diag1["gains"][1:] == gains0[1:], f"other gains changed: {gains0} -> {diag1['gains']}")
        figures["in_range"] = {"kp_before": before, "kp_set": new, "answer": value, "status": status["message"],
                               "daemon_kp_next": diag1["gains"][0]}

        bad = 1e6
        answered_ns, value, status = await set_kp(client, name, bad, "set-out-of-range")
        expect(math.isclose(value, new), f"out of range: answered kp {value}, want the present {new}")
        expect(status["level"] >= 1 and "rejected" in status["message"], f"out of range: status {status}")
        expect("gain_out_of_range" in status["message"], f"out of range: reason not named: {status['message']}")
        diag2 = await next_diagnostics_after(client, answered_ns)
        expect(diag2["gains"] == diag1["gains"], f"out of range changed the gains: {diag1['gains']} -> {diag2['gains']}")
        figures["out_of_range"] = {"kp_set": bad, "answer": value, "status": status["message"],
                                   "daemon_kp_next": diag2["gains"][0]}
        # no closing handshake: its close frame would wait behind the frames it never read
        stalled.transport.abort()
    return figures


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", required=True)
    parser.add_argument("--axis", required=True)
    parser.add_argument("--min-rate", type=int, default=150)
    parser.add_argument("--json")
    args = parser.parse_args()
    try:
        figures = asyncio.run(run(args))
    except CheckFailed as failure:
        print(f"foxglove check: FAILED: {failure}", file=sys.stderr)
        return 1
    text = json.dumps(figures, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
