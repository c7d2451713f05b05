"""Measures the end-to-end latency of puma/<arm>/state: from the control node's publication
(its `published_unix_ns` stamp) to this process's subscriber callback, on one machine (same
clock). Start the node with the rate to test, e.g. `puma serve --state-rate 1000`.

    python3 clients/python/latency.py [--seconds 10] [--endpoint tcp/127.0.0.1:7447]

Also times two task round trips: a refused `move` (answered without queueing) and a
controller switch (through the task queue and the servo loop).
Prints one JSON line.
"""

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from puma_client import PumaClient, PumaError  # noqa: E402


def quantile(sorted_values, p):
    if not sorted_values:
        return float("nan")
    k = min(len(sorted_values) - 1, max(0, int(round(p * (len(sorted_values) - 1)))))
    return sorted_values[k]


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--endpoint", default="tcp/127.0.0.1:7447")
    parser.add_argument("--arm", default="puma560")
    parser.add_argument("--seconds", type=float, default=10.0)
    args = parser.parse_args()
    with PumaClient(args.endpoint, args.arm, watch=False) as client:
        measure(client, args)


def measure(client, args):
    client.state(timeout_s=10.0)
    latencies_us = []
    received = [0]

    def on_state(state, received_ns):
        received[0] += 1
        latencies_us.append((received_ns - state["published_unix_ns"]) / 1e3)

    client.on_state(on_state)
    time.sleep(args.seconds)
    n = received[0]
    lat = sorted(latencies_us)
    rtt = []
    for _ in range(200):
        t0 = time.perf_counter()
        try:
            client.request("move", {"joint_rad": [0.0, 0.0, 0.0]})
        except PumaError:
            pass
        rtt.append((time.perf_counter() - t0) * 1e3)
    rtt.sort()
    # A command carried out by the servo loop: a controller switch (executor, loop, reply).
    switch = []
    for _ in range(200):
        t0 = time.perf_counter()
        client.controller("pd")
        switch.append((time.perf_counter() - t0) * 1e3)
    switch.sort()
    print(json.dumps({
        "messages": n,
        "rate_hz": n / args.seconds,
        "state_latency_us": {"p50": quantile(lat, 0.5), "p99": quantile(lat, 0.99),
                             "max": lat[-1] if lat else None},
        "refused_task_round_trip_ms": {"p50": quantile(rtt, 0.5), "p99": quantile(rtt, 0.99)},
        "controller_switch_round_trip_ms": {"p50": quantile(switch, 0.5),
                                            "p99": quantile(switch, 0.99)},
    }))


if __name__ == "__main__":
    main()
