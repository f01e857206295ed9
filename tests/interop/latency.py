"""Latency of `GET /v1/jobs/{id}` while the service's workers are busy.

    slurry serve --addr 127.0.0.1:18081 --data-dir /tmp/latency &
    python3 tests/interop/latency.py http://127.0.0.1:18081 [--jobs 2] [--seconds 5]

Submits `--jobs` settling-disk runs, waits until they all run, then polls one job's status
over one keep-alive connection for `--seconds` and prints the median, 99th percentile and
largest latency; then dismisses the jobs. Standard library only.
"""

import argparse
import http.client
import json
import pathlib
import time
import urllib.parse


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("server")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=5.0)
    args = ap.parse_args()
    u = urllib.parse.urlparse(args.server)
    c = http.client.HTTPConnection(u.hostname, u.port)
    scenario = (pathlib.Path(__file__).parents[2] / "scenarios" / "settling-disk.json").read_text()

    def call(method, path, body=None):
        headers = {"Content-Type": "application/json"} if body else {}
        c.request(method, path, body, headers)
        r = c.getresponse()
        data = r.read()
        return r.status, (json.loads(data) if data else None)

    ids = [call("POST", "/v1/jobs", scenario)[1]["jobID"] for _ in range(args.jobs)]
    while call("GET", "/v1/jobs?status=running")[1]["total"] < args.jobs:
        time.sleep(0.05)
    lat = []
    end = time.time() + args.seconds
    while time.time() < end:
        t = time.perf_counter()
        status, _ = call("GET", f"/v1/jobs/{ids[0]}")
        lat.append(time.perf_counter() - t)
        assert status == 200
    running = call("GET", "/v1/jobs?status=running")[1]["total"]
    lat.sort()
    print(f"{len(lat)} requests while {running} jobs ran: p50 {1e3 * lat[len(lat) // 2]:.2f} ms, "
          f"p99 {1e3 * lat[int(len(lat) * 0.99)]:.2f} ms, max {1e3 * lat[-1]:.2f} ms")
    for i in ids:
        call("DELETE", f"/v1/jobs/{i}")


if __name__ == "__main__":
    main()
