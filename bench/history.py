#!/usr/bin/env python3
"""History latency through HTTP (figures, never pass/fail): one keep-alive
client asks a running torsiond for 1000 points of one channel over the last
hour and the last 24 h, N times each, and prints the median and the minimum.
Usage: bench/history.py PORT [N]"""
import http.client
import json
import statistics
import sys
import time

port = int(sys.argv[1])
n = int(sys.argv[2]) if len(sys.argv) > 2 else 101
c = http.client.HTTPConnection("127.0.0.1", port)
c.request("GET", "/api/v1/status")
to = int(json.loads(c.getresponse().read())["time"])
for span in (3600, 86400):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        c.request("GET", f"/api/v1/history?channels=shaft_out_torque_Nm&from={to - span}&to={to}&points=1000")
        r = c.getresponse()
        body = r.read()
        if r.status != 200:
            sys.exit(f"history: {r.status} {body[:200]!r}")
        ts.append(time.perf_counter() - t0)
    print(f"history, 1000 points of one channel over the last {span:5d} s through HTTP keep-alive: "
          f"median of {n} {1e3 * statistics.median(ts):.2f} ms (min {1e3 * min(ts):.2f}; target < 20 ms over 24 h)")
