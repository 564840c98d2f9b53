#!/usr/bin/env python3
"""Drive thrustlab's bench from a script: arm the rig, run an ADRC speed step, wait for it,
print its metrics and download its full-rate series as CSV. Standard library only.

    python3 docs/examples/speed_test.py [BASE_URL] [OUT.csv]

BASE_URL defaults to http://127.0.0.1:8080 (`thrustlab serve`); OUT.csv to series.csv.
The API is described in docs/api.md and at BASE_URL/api/openapi.json.
"""

import json
import sys
import time
import urllib.error
import urllib.request

BASE = sys.argv[1] if len(sys.argv) > 1 else "http://127.0.0.1:8080"
OUT = sys.argv[2] if len(sys.argv) > 2 else "series.csv"
session = None  # issued by the server on the first request


def call(method, path, body=None):
    """One request; returns the parsed JSON (or the bytes of a file). Raises on an error
    status with the server's message, which names the field at fault."""
    global session
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(BASE + path, data=data, method=method)
    if data is not None:
        req.add_header("Content-Type", "application/json")
    if session:
        req.add_header("X-Thrustlab-Session", session)
    try:
        with urllib.request.urlopen(req, timeout=30) as resp:
            session = resp.headers.get("X-Thrustlab-Session", session)
            raw = resp.read()
            kind = resp.headers.get("Content-Type", "")
            return json.loads(raw) if kind.startswith("application/json") else raw
    except urllib.error.HTTPError as e:
        err = json.loads(e.read())["error"]
        where = f" ({err['field']})" if err.get("field") else ""
        sys.exit(f"{method} {path}: {e.code} {err['code']}{where}: {err['message']}")


call("GET", "/api/health")  # gets a session id
call("POST", "/api/rig/arm", {"confirm": True})
try:
    job = call(
        "POST",
        "/api/speed-tests",
        {
            "controller": "adrc",
            "adrc": {"omega_o": 150.0, "omega_c": 30.0},
            "step": {"from_rpm": 2000.0, "to_rpm": 3000.0, "pre_s": 1.0, "hold_s": 1.5},
        },
    )
    # Poll the job; every request renews this session's control lease (2 s).
    while True:
        state = call("GET", job["url"])
        if state["status"] in ("done", "failed", "cancelled"):
            break
        print(f"{state['status']}: {100 * state['progress']:.0f} % {state['message']}")
        time.sleep(0.25)
finally:
    call("POST", "/api/rig/disarm")

if state["status"] != "done":
    sys.exit(f"the speed test ended {state['status']}: {state['message']}")
report = state["result"]  # a SpeedTestReport: the run, its series, metrics and gains
m = report["metrics"]
s = lambda x: "–" if x is None else f"{x:.3f}"  # noqa: E731 (a time the step never reached is null)
print(
    f"rise time {s(m['rise_time_s'])} s, settling time {s(m['settling_time_s'])} s, "
    f"overshoot {m['overshoot_pct']:.1f} %, loop {report['rate_hz']:.0f} Hz"
)
csv = call("GET", f"/api/runs/{report['run_id']}/files/series.csv")
with open(OUT, "wb") as f:
    f.write(csv)
print(f"{OUT}: {len(csv.splitlines())} lines")
