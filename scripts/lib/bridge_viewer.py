#!/usr/bin/env python3
"""A viewer of pneuma-bridge for the side-by-side load figure (scripts/bridge-impact): a
Foxglove WebSocket client (PyPI `websockets`, the client of foxglove_check.py) subscribed to
state and diagnostics for --seconds, and a Prometheus scrape of --metrics once a second
(PyPI `prometheus-client`'s parser), as a person with Foxglove and a Prometheus server would
load it. Prints its counts as JSON.

  bridge_viewer.py --url ws://127.0.0.1:PORT --metrics http://127.0.0.1:PORT/metrics --seconds S
"""

import argparse
import asyncio
import json
import sys
import time
import urllib.request

from prometheus_client.parser import text_string_to_metric_families
from websockets.asyncio.client import connect

from foxglove_check import SUBPROTOCOLS, Client


def scrape(url):
    with urllib.request.urlopen(url, timeout=2) as response:
        return len(list(text_string_to_metric_families(response.read().decode())))


async def run(args):
    figures = {"state_messages": 0, "diagnostics_messages": 0, "scrapes": 0, "families": 0}
    async with connect(args.url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=10) as ws:
        client = Client(ws)
        await client.until(lambda: any(t.endswith("/state") for t in client.channels), 10, "advertise")
        subscriptions = []
        for sub_id, (topic, channel) in enumerate(client.channels.items(), start=1):
            if topic.endswith("/state") or topic.endswith("/diagnostics"):
                client.subscriptions[sub_id] = topic
                subscriptions.append({"id": sub_id, "channelId": channel["id"]})
        await client.send({"op": "subscribe", "subscriptions": subscriptions})
        end = time.monotonic() + args.seconds
        next_scrape = time.monotonic()
        while time.monotonic() < end:
            if args.metrics and time.monotonic() >= next_scrape:
                next_scrape += 1.0
                figures["families"] = await asyncio.to_thread(scrape, args.metrics)
                figures["scrapes"] += 1
            try:
                await client.next_frame(min(0.2, max(0.0, end - time.monotonic())))
            except asyncio.TimeoutError:
                pass
            # keep memory flat over a long run: count, then forget
            figures["state_messages"] += len(client.state)
            figures["diagnostics_messages"] += len(client.diagnostics)
            client.state.clear()
            client.diagnostics.clear()
    return figures


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--url", required=True)
    parser.add_argument("--metrics")
    parser.add_argument("--seconds", type=float, required=True)
    args = parser.parse_args()
    figures = asyncio.run(run(args))
    print(json.dumps(figures))
    return 0 if figures["state_messages"] > 0 else 1


if __name__ == "__main__":
    sys.exit(main())
