#!/usr/bin/env python3
"""The axis on zenoh read by an independent client (PyPI eclipse-zenoh), for
scripts/checks/49-zenoh-remote.sh (docs/remote.md).

  zenoh_remote_check.py subscribe ENDPOINT SITE AXIS SECONDS USER PASSWORD
      connects as a client, fetches the JSON Schemas with `schema/<name>` queries, subscribes
      to `state` for SECONDS and checks every message against the state schema (every
      required property present with its JSON type), `seq` consecutive; queries `status` and
      `config` and checks them against theirs. Prints one summary line; exit 1 on a failure.
  zenoh_remote_check.py refused ENDPOINT SITE AXIS USER PASSWORD
      a client with these (wrong or no) credentials must not get a session or any reply.
  zenoh_remote_check.py command ENDPOINT SITE AXIS USER PASSWORD KIND JSON EXPECT
      sends the command JSON on `command/KIND` (attachment: the user) and checks the outcome:
      EXPECT `accepted` (the daemon's reply, accepted), `rejected` (the daemon's reply, not
      accepted), `refused` (the bridge's refusal, an error reply) or `denied` (zenoh's access
      control: no reply at all).
  zenoh_remote_check.py forge ENDPOINT SITE AXIS USER PASSWORD READER READER_PASSWORD
      USER publishes forged state messages and answers `status` itself; READER must get
      neither (the bridge's access control: remote nodes are read-only).
  zenoh_remote_check.py flood ENDPOINT SITE AXIS USER PASSWORD N
      N `status` queries at once, then collects the replies; prints how many were answered
      (the bridge answers 16 per loop tick at most and drops the oldest of 64 queued: a flood
      loses queries, never the daemon's loop); fails when none was answered or the bridge
      stopped publishing meanwhile.
  zenoh_remote_check.py router ENDPOINT DICTIONARY_FILE
      a zenoh router (PyPI eclipse-zenoh in router mode: a site's router, docs/remote.md#topology)
      listening on ENDPOINT, asking every node for a user and password of DICTIONARY_FILE;
      prints "router up" and runs until SIGTERM or SIGINT.
  zenoh_remote_check.py mcap FILE AXIS MIN_MESSAGES
      the remote logger's MCAP (python mcap): the state channel on the local log's topic and
      schema, at least MIN_MESSAGES messages, the MCAP sequence (the bridge's seq) strictly
      consecutive (no gap), log times non-decreasing.
"""
import json
import sys
import time


def client_config(endpoint, user, password):
    import zenoh

    conf = {
        "mode": "client",
        "connect": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}},
    }
    if user:
        conf["transport"] = {"auth": {"usrpwd": {"user": user, "password": password}}}
    return zenoh.Config.from_json5(json.dumps(conf))


TYPES = {
    "integer": lambda v: isinstance(v, int) and not isinstance(v, bool),
    "number": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "boolean": lambda v: isinstance(v, bool),
    "string": lambda v: isinstance(v, str),
    "array": lambda v: isinstance(v, list),
    "object": lambda v: isinstance(v, dict),
    "null": lambda v: v is None,
}


def check(value, schema, where):
    """A small JSON Schema check: type, const, required, properties, items, anyOf."""
    if "anyOf" in schema:
        errors = [check(value, s, where) for s in schema["anyOf"]]
        if all(errors):
            return f"{where}: matches none of anyOf ({errors[0]})"
        return None
    if "const" in schema and value != schema["const"]:
        return f"{where}: {value!r} != const {schema['const']!r}"
    kind = schema.get("type")
    if kind and not TYPES[kind](value):
        return f"{where}: {value!r} is not {kind}"
    if kind == "object":
        for name in schema.get("required", []):
            if name not in value:
                return f"{where}: required {name!r} missing"
        for name, sub in schema.get("properties", {}).items():
            if name in value:
                error = check(value[name], sub, f"{where}.{name}")
                if error:
                    return error
    if kind == "array":
        if "minItems" in schema and len(value) < schema["minItems"]:
            return f"{where}: fewer than {schema['minItems']} items"
        if "items" in schema:
            for i, item in enumerate(value):
                error = check(item, schema["items"], f"{where}[{i}]")
                if error:
                    return error
    return None


def get_one(session, key, timeout=5.0):
    replies = list(session.get(key, timeout=timeout))
    oks = [r.ok for r in replies if r.ok is not None]
    if not oks:
        errs = [r.err.payload.to_string() for r in replies if r.err is not None]
        raise SystemExit(f"no reply to {key} (errors: {errs})")
    return json.loads(oks[0].payload.to_string()), str(oks[0].encoding)


def subscribe(endpoint, site, axis, seconds, user, password):
    import zenoh

    prefix = f"pneuma/{site}/{axis}"
    with zenoh.open(client_config(endpoint, user, password)) as session:
        schemas = {}
        for name in ["state", "diagnostics", "events", "status", "config"]:
            schemas[name], _ = get_one(session, f"{prefix}/schema/{name}")
        received = []
        encodings = set()
        sizes = []

        def on_sample(sample):
            encodings.add(str(sample.encoding))
            text = sample.payload.to_string()
            sizes.append(len(text))
            received.append(json.loads(text))

        diagnostics_sizes = []
        subscriber = session.declare_subscriber(f"{prefix}/state", on_sample)
        diagnostics = session.declare_subscriber(
            f"{prefix}/diagnostics", lambda s: diagnostics_sizes.append(len(s.payload.to_bytes()))
        )
        time.sleep(seconds)
        subscriber.undeclare()
        diagnostics.undeclare()
        status, status_encoding = get_one(session, f"{prefix}/status")
        config, _ = get_one(session, f"{prefix}/config")
    failures = []
    if len(received) < 10:
        failures.append(f"only {len(received)} state messages in {seconds} s")
    for i, message in enumerate(received):
        error = check(message, schemas["state"], f"state[{i}]")
        if error:
            failures.append(error)
            break
    seqs = [m["seq"] for m in received]
    gaps = sum(1 for a, b in zip(seqs, seqs[1:]) if b != a + 1)
    if gaps:
        failures.append(f"{gaps} gaps in seq")
    cycles = [m["cycle"] for m in received]
    if cycles != sorted(cycles):
        failures.append("cycles out of order")
    for name, value in [("status", status), ("config", config)]:
        error = check(value, schemas[name], name)
        if error:
            failures.append(error)
    if status["axis"] != axis or status["site"] != site or not status["daemon_connected"]:
        failures.append(f"status: {status['site']}/{status['axis']} connected {status['daemon_connected']}")
    if encodings != {"application/json;pneuma.state.v1"}:
        failures.append(f"state encodings {encodings}")
    if "pneuma.status.v1" not in status_encoding:
        failures.append(f"status encoding {status_encoding}")
    if not config["period_ns"] > 0:
        failures.append(f"config period_ns {config['period_ns']}")
    rate = (len(received) - 1) / max(1e-9, (received[-1]["monotonic_ns"] - received[0]["monotonic_ns"]) * 1e-9) if len(received) > 1 else 0
    print(
        f"zenoh subscriber: {len(received)} state messages in {seconds} s "
        f"({rate:.1f} Hz of daemon time), seq {seqs[0] if seqs else '-'}..{seqs[-1] if seqs else '-'}, "
        f"{gaps} gaps, every message valid against schema/state, "
        f"{sum(sizes) / max(1, len(sizes)):.0f} bytes of JSON each (diagnostics: "
        f"{len(diagnostics_sizes)} of {sum(diagnostics_sizes) / max(1, len(diagnostics_sizes)):.0f} bytes); status: machine_state "
        f"{status['state']['machine_state'] if status['state'] else '-'}, published {status['published']}; "
        f"config: period {config['period_ns']} ns, kd {config['kd']}"
    )
    if failures:
        print("FAIL: " + "; ".join(failures))
        return 1
    return 0


def refused(endpoint, site, axis, user, password):
    import zenoh

    try:
        with zenoh.open(client_config(endpoint, user, password)) as session:
            replies = list(session.get(f"pneuma/{site}/{axis}/status", timeout=3.0))
            got = any(r.ok is not None for r in replies)
    except zenoh.ZError as error:
        print(f"refused at connect as expected (user {user or '(none)'!r}): {str(error).splitlines()[0][:120]}")
        return 0
    print(f"FAIL: user {user!r} got a session ({'and a status reply' if got else 'no reply'})")
    return 1


def command(endpoint, site, axis, user, password, kind, payload, expect):
    import zenoh

    # KIND may be a whole key expression (a wildcard one, to check the bridge refuses it)
    key = kind if kind.startswith("pneuma/") else f"pneuma/{site}/{axis}/command/{kind}"
    with zenoh.open(client_config(endpoint, user, password)) as session:
        replies = list(session.get(key, payload=payload, attachment=user, timeout=3.0))
    oks = [json.loads(r.ok.payload.to_string()) for r in replies if r.ok is not None]
    errs = [r.err.payload.to_string() for r in replies if r.err is not None]
    if oks:
        outcome = "accepted" if oks[0]["accepted"] else "rejected"
        detail = oks[0]["text"]
    elif errs:
        outcome, detail = "refused", errs[0]
    else:
        outcome, detail = "denied", "no reply (access control)"
    print(f"{user} {kind} {payload}: {outcome} ({detail})")
    if outcome != expect:
        print(f"FAIL: expected {expect}")
        return 1
    return 0


def law_now(endpoint, site, axis, user, password):
    import zenoh

    with zenoh.open(client_config(endpoint, user, password)) as session:
        status, _ = get_one(session, f"pneuma/{site}/{axis}/status")
    return status["state"]["law"]


def flood(endpoint, site, axis, user, password, count):
    import zenoh

    key = f"pneuma/{site}/{axis}/status"
    start = time.monotonic()
    with zenoh.open(client_config(endpoint, user, password)) as session:
        before, _ = get_one(session, key)
        pending = [session.get(key, timeout=2.0) for _ in range(int(count))]
        answered = sum(1 for handler in pending if any(r.ok is not None for r in handler))
        elapsed = time.monotonic() - start
        time.sleep(1.0)
        after, _ = get_one(session, key)
    published = after["published"]["state"] - before["published"]["state"]
    print(f"query flood: {count} status queries at once, {answered} answered in {elapsed:.2f} s; "
          f"{published} state messages published meanwhile")
    if answered == 0 or published < 20:
        print("FAIL: the bridge stopped answering or publishing under the flood")
        return 1
    return 0


def forge(endpoint, site, axis, user, password, reader_user, reader_password):
    """USER publishes a forged state message and declares a queryable on `status`; a second
    client (READER) must see neither: the bridge's access control makes remote nodes read-only."""
    import zenoh

    state_key = f"pneuma/{site}/{axis}/state"
    seen = []
    with zenoh.open(client_config(endpoint, reader_user, reader_password)) as reader, \
            zenoh.open(client_config(endpoint, user, password)) as forger:
        reader.declare_subscriber(state_key, lambda s: seen.append(json.loads(s.payload.to_string())))
        forger.declare_queryable(f"pneuma/{site}/{axis}/status",
                                 lambda q: q.reply(q.key_expr, json.dumps({"forged": True})))
        time.sleep(0.5)
        for _ in range(20):
            forger.put(state_key, json.dumps({"seq": 0, "forged": True, "y": 999.0}))
            time.sleep(0.02)
        time.sleep(0.5)
        replies = list(reader.get(f"pneuma/{site}/{axis}/status", timeout=2.0))
    forged_states = sum(1 for m in seen if m.get("forged"))
    forged_replies = sum(1 for r in replies if r.ok is not None and "forged" in r.ok.payload.to_string())
    real = len(seen) - forged_states
    print(f"forgery by {user}: {forged_states} forged state messages and {forged_replies} forged "
          f"status replies reached {reader_user} ({real} real state messages did)")
    if forged_states or forged_replies or real == 0:
        print("FAIL: a remote node could publish on the axis's keys or answer its queries")
        return 1
    return 0


def mcap_check(path, axis, min_messages):
    from mcap.reader import make_reader

    topic = f"/pneuma/{axis}/state"
    sequences, log_times, schema_names = [], [], set()
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=[topic]):
            schema_names.add(schema.name if schema else None)
            sequences.append(message.sequence)
            log_times.append(message.log_time)
            json.loads(message.data)
    failures = []
    if len(sequences) < min_messages:
        failures.append(f"{len(sequences)} state messages < {min_messages}")
    gaps = sum(1 for a, b in zip(sequences, sequences[1:]) if b != a + 1)
    if gaps:
        failures.append(f"{gaps} gaps in the sequence")
    if log_times != sorted(log_times):
        failures.append("log times go back")
    if schema_names != {"pneuma.StateSample.v1"}:
        failures.append(f"schemas {schema_names}")
    print(f"remote MCAP {path}: {len(sequences)} state messages on {topic}, sequence "
          f"{sequences[0] if sequences else '-'}..{sequences[-1] if sequences else '-'}, {gaps} gaps")
    if failures:
        print("FAIL: " + "; ".join(failures))
        return 1
    return 0


def router(endpoint, dictionary_file):
    import signal
    import zenoh

    conf = {
        "mode": "router",
        "listen": {"endpoints": [endpoint]},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"auth": {"usrpwd": {"dictionary_file": dictionary_file}}},
    }
    stop = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    session = zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))
    print(f"router up on {endpoint} (zid {session.zid()})", flush=True)
    while not stop:
        time.sleep(0.05)
    session.close()
    print("router stopped", flush=True)
    return 0


def main(argv):
    if len(argv) >= 2 and argv[1] == "subscribe" and len(argv) == 8:
        return subscribe(argv[2], argv[3], argv[4], float(argv[5]), argv[6], argv[7])
    if len(argv) >= 2 and argv[1] == "refused" and len(argv) == 7:
        return refused(*argv[2:7])
    if len(argv) >= 2 and argv[1] == "command" and len(argv) == 10:
        return command(*argv[2:10])
    if len(argv) >= 2 and argv[1] == "law" and len(argv) == 7:
        print(law_now(*argv[2:7]))
        return 0
    if len(argv) >= 2 and argv[1] == "forge" and len(argv) == 9:
        return forge(*argv[2:9])
    if len(argv) >= 2 and argv[1] == "flood" and len(argv) == 8:
        return flood(*argv[2:8])
    if len(argv) >= 2 and argv[1] == "router" and len(argv) == 4:
        return router(argv[2], argv[3])
    if len(argv) >= 2 and argv[1] == "mcap" and len(argv) == 5:
        return mcap_check(argv[2], argv[3], int(argv[4]))
    print(__doc__)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv))
